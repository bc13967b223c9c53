"""Boundary caps of a tet mesh of a convex polyhedron, and their removal.

A cap is a tet with two faces on the boundary: it sits on a boundary edge, its four nodes on
the surface. Where the two boundary faces are nearly coplanar (a hull edge whose dihedral angle
is near 180 degrees) the cap is a sliver that no mesh optimizer can improve, since it moves no
boundary node: on the demo sample at h = 8 mm these are the thinnest elements of the mesh
(0.20 mm high for 7.9 mm long), and the thinnest face that may touch sets the contact's bound
of the stable step (docs/contact.md Sect. 8). Removing the cap is an edge flip of the surface:
its two inner faces become the boundary. The body loses the cap's volume (a thin wedge along the
edge) and is no longer exactly convex there.

    X, cells, removed = peel_boundary_caps(X, cells, ratio, max_volume_fraction)

X (n, 3) node positions, cells (m, 4 | 10) node indices whose first four are the vertices (the
edge nodes of 10-node tets lie on straight edges). A cap is removed while its smallest height
(3V/A over its faces) is below ``ratio`` times its longest edge, thinnest first, one at a time,
while the volume removed stays within ``max_volume_fraction`` of the mesh's, and only where the
surface stays a closed 2-manifold (the edge joining the cap's two inner vertices is not a
boundary edge already); nodes no cell uses any more are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# local faces of a tet: face f is opposite vertex f
_FACES = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])


@dataclass(frozen=True)
class Removed:
    count: int     # caps removed
    volume: float  # their volume [m^3]


def tet_heights(X: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(volume (m,), height 3V/A of every face (m, 4), longest edge (m,)) of the tets (m, 4)."""
    x = X[tets]
    vol = np.abs(np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0])) / 6.0
    area = np.stack([0.5 * np.linalg.norm(np.cross(x[:, f[1]] - x[:, f[0]], x[:, f[2]] - x[:, f[0]]), axis=1)
                     for f in _FACES], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(area > 0.0, 3.0 * vol[:, None] / area, 0.0)
    edges = np.linalg.norm(x[:, :, None] - x[:, None, :], axis=3).reshape(len(tets), -1)
    return vol, h, edges.max(axis=1)


def _boundary(tets: np.ndarray) -> np.ndarray:
    """(m, 4) bool: face f of tet i lies on the boundary (belongs to no other tet)."""
    keys = np.sort(tets[:, _FACES].reshape(-1, 3), axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    return (counts[inverse.ravel()] == 1).reshape(-1, 4)


def _boundary_edges(tets: np.ndarray, on_boundary: np.ndarray) -> set:
    faces = tets[:, _FACES][on_boundary]
    return {tuple(sorted((int(f[a]), int(f[b])))) for f in faces for a, b in ((0, 1), (1, 2), (2, 0))}


def peel_boundary_caps(X: np.ndarray, cells: np.ndarray, ratio: float,
                       max_volume_fraction: float) -> tuple[np.ndarray, np.ndarray, Removed]:
    """The mesh without its thin boundary caps (module docstring), and what was removed."""
    cells = np.asarray(cells)
    count, volume = 0, 0.0
    budget = max_volume_fraction * float(tet_heights(X, cells[:, :4])[0].sum())
    refused: set = set()  # caps that would pinch the surface or exceed the budget (by their vertices)
    while len(cells) > 1:
        tets = cells[:, :4]
        bnd = _boundary(tets)
        vol, h, longest = tet_heights(X, tets)
        thin = (bnd.sum(axis=1) == 2) & (h.min(axis=1) < ratio * longest)
        order = [i for i in np.argsort(h.min(axis=1) / longest, kind="stable") if thin[i]]
        order = [i for i in order if tuple(sorted(tets[i])) not in refused]
        if not order:
            break
        i = order[0]
        inner = tets[i][np.flatnonzero(bnd[i])]  # the vertex opposite a boundary face is an inner-face vertex
        c, d = sorted(int(v) for v in inner)
        if volume + vol[i] > budget or (c, d) in _boundary_edges(tets, bnd):
            refused.add(tuple(sorted(tets[i])))
            continue
        count, volume = count + 1, volume + float(vol[i])
        cells = np.delete(cells, i, axis=0)
    used = np.unique(cells)
    if len(used) < len(X):
        new = np.full(len(X), -1, dtype=np.int64)
        new[used] = np.arange(len(used))
        X, cells = X[used], new[cells]
    return X, cells, Removed(count, volume)
