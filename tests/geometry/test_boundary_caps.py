"""Boundary caps (fdem.geometry.boundary_caps): a hand-built cap is peeled off with its volume
and nothing else; the hull meshes of the tiny sample keep a closed 2-manifold surface, lose
exactly the reported volume, within the per-particle budget, and have no thin cap left."""
from pathlib import Path

import numpy as np
import pytest

from fdem.experiments import triaxial
from fdem.geometry import boundary_caps, meshing
from fdem.samples import sample as sample_mod

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "tiny_sample"
RATIO = triaxial.SPECIMEN.defaults()["cap_ratio"]  # the triaxial specimen's


def roof(eps: float):
    """Three tets: the cap (a, b, c, d) on the edge ab with its two faces abc, abd on the boundary,
    nearly coplanar (c and d raised by eps above the plane z = 0 through ab), under two tets that
    join c, d to the apex e."""
    X = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.5, eps], [0.5, -0.5, eps], [0.5, 0, 1.0]])
    return X, np.array([[0, 1, 2, 3], [0, 2, 3, 4], [1, 2, 3, 4]])


def with_edge_nodes(X, tets):
    """10-node tets (gmsh order: edges 01, 12, 20, 30, 32, 31) with a node at every edge midpoint."""
    pairs = [(0, 1), (1, 2), (2, 0), (3, 0), (3, 2), (3, 1)]
    mid, pts, cells = {}, [*X], []
    for t in tets:
        row = list(t)
        for a, b in pairs:
            key = tuple(sorted((t[a], t[b])))
            if key not in mid:
                mid[key] = len(pts)
                pts.append(0.5 * (X[key[0]] + X[key[1]]))
            row.append(mid[key])
        cells.append(row)
    return np.array(pts), np.array(cells)


def surface_is_closed_manifold(tets) -> bool:
    bnd = boundary_caps._boundary(tets)
    faces = tets[:, boundary_caps._FACES][bnd]
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return bool(np.all(counts == 2))


def test_a_thin_cap_is_peeled_off_with_exactly_its_volume():
    X, tets = roof(0.01)
    vol, h, longest = boundary_caps.tet_heights(X, tets)
    assert h[0].min() < 0.15 * longest[0] and np.all(h[1:].min(axis=1) >= 0.15 * longest[1:])  # only the cap is thin
    X2, t2, removed = boundary_caps.peel_boundary_caps(X, tets, 0.15, 1.0)
    assert removed.count == 1 and removed.volume == pytest.approx(vol[0], rel=1e-14)
    assert np.array_equal(t2, tets[1:]) and np.array_equal(X2, X)  # a and b stay: the other tets use them
    assert surface_is_closed_manifold(t2)
    assert boundary_caps.tet_heights(X2, t2)[0].sum() == pytest.approx(vol.sum() - vol[0], rel=1e-14)


def test_a_thick_cap_or_one_beyond_the_volume_budget_is_kept():
    X, tets = roof(0.3)
    assert boundary_caps.peel_boundary_caps(X, tets, 0.15, 1.0)[2].count == 0
    X, tets = roof(0.01)
    vol = boundary_caps.tet_heights(X, tets)[0]
    budget = 0.99 * vol[0] / vol.sum()
    X2, t2, removed = boundary_caps.peel_boundary_caps(X, tets, 0.15, budget)
    assert removed.count == 0 and np.array_equal(t2, tets)


def test_ten_node_cells_lose_the_edge_node_only_the_cap_used():
    X, tets = with_edge_nodes(*roof(0.01))
    X2, c2, removed = boundary_caps.peel_boundary_caps(X, tets, 0.15, 1.0)
    assert removed.count == 1 and len(X2) == len(X) - 1  # the midpoint of ab
    assert c2.shape == (2, 10) and c2.max() == len(X2) - 1
    pairs = [(0, 1), (1, 2), (2, 0), (3, 0), (3, 2), (3, 1)]
    for row in c2:  # every edge node still sits at its edge's midpoint
        for k, (a, b) in enumerate(pairs):
            assert np.array_equal(X2[row[4 + k]], 0.5 * (X2[row[a]] + X2[row[b]]))


@pytest.mark.parametrize("order", [1, 2])
def test_hull_meshes_of_the_tiny_sample_keep_closed_surfaces_and_lose_the_reported_volume(order):
    sample = sample_mod.load(SAMPLE)
    P = sample.mesh(0.008, order, cap_ratio=RATIO)
    assert P.caps_removed > 0
    x = np.asarray(P.mesh.geometry.x)
    tets = P.mesh.geometry.dofmap.array.reshape(P.n_cells, -1)[:, :4]  # geometry nodes of the vertices
    vol, h, longest = boundary_caps.tet_heights(x, tets)
    poc = np.asarray(P.particle_of_cell)
    hull_volume = np.array([np.pi * hull.d_eq ** 3 / 6 for hull in sample.hulls])
    lost = hull_volume - np.bincount(poc, weights=vol, minlength=len(hull_volume))
    assert lost.sum() == pytest.approx(P.caps_volume, rel=1e-6, abs=1e-15)
    assert np.all(lost <= meshing.HULL_CAP_VOLUME * hull_volume * (1 + 1e-9) + 1e-15)
    for p in range(len(hull_volume)):
        mine = tets[poc == p]
        assert surface_is_closed_manifold(mine)
    n_bnd = np.zeros(len(tets), dtype=int)
    for p in range(len(hull_volume)):
        idx = np.flatnonzero(poc == p)
        n_bnd[idx] = boundary_caps._boundary(tets[idx]).sum(axis=1)
    thin_caps = (n_bnd == 2) & (h.min(axis=1) < RATIO * longest)
    print(f"[ measured ] tiny sample, h = 8 mm, P{order}: {P.caps_removed} caps removed, "
          f"{P.caps_volume / hull_volume.sum():.2e} of the volume; thin caps left: {thin_caps.sum()}")
    # what is left is a cap the budget or the manifold rule kept: none on this sample
    assert thin_caps.sum() == 0
