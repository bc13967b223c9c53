"""Which particles a rank's model holds, when each rank meshes only what it needs (docs/parallel.md,
"Distributing the memory"): the split of a sample's particles before anything is meshed, and
the particles near a rank's own ones (its halo), whose elements its contact couples may involve.

The contact lists a couple when the boxes of two elements come within the search buffer of each
other (contact::BroadPhase), and an element's box lies inside its particle's box. So a rank needs
the particles whose boxes come within the buffer of one of its own particles' boxes, plus what
the particles may move until the halo is made anew: `local_particles(..., margin)`.
"""

from __future__ import annotations

import numpy as np

from fdem.errors import ConfigError
from fdem.parallel.partition import coordinate_bisection


def estimated_tets(sample, h: float, h_relative: bool = False) -> np.ndarray:
    """(n_particles,) the tets a particle's mesh will have, up to a factor common to all: its
    volume over the cube of its element size (the weights of a split made before meshing)."""
    return np.array([hull.volume / (h * hull.d_eq if h_relative else h) ** 3 for hull in sample.hulls])


def split_sample(sample, n_ranks: int, h: float, h_relative: bool = False, axes: dict | None = None) -> np.ndarray:
    """(n_particles,) int32: the rank of every particle, by coordinate bisection of the placed
    particles' centres weighted by their estimated tets, before anything is meshed (the same
    split on every rank). ConfigError if there are fewer particles than ranks."""
    centres = np.asarray(sample.translations, dtype=float).reshape(-1, 3)
    return coordinate_bisection(centres, estimated_tets(sample, h, h_relative), int(n_ranks), axes).astype(np.int32)


def particle_boxes(sample) -> np.ndarray:
    """(n_particles, 6) the axis-aligned boxes (lo, hi) of the placed particles [m]."""
    out = np.empty((len(sample), 6))
    for i in range(len(sample)):
        v = sample.placed(i).vertices
        out[i, :3], out[i, 3:] = v.min(axis=0), v.max(axis=0)
    return out


def local_particles(boxes: np.ndarray, owner: np.ndarray, rank: int, margin: float) -> np.ndarray:
    """Increasing ids of the particles a rank's model holds: its own (owner == rank), and every
    other whose box comes within `margin` of an own particle's box (on every axis)."""
    boxes = np.asarray(boxes, dtype=float)
    owner = np.asarray(owner)
    if boxes.ndim != 2 or boxes.shape[1] != 6 or len(boxes) != len(owner):
        raise ConfigError(f"local_particles: boxes must be (n_particles, 6) with one owner each, got {boxes.shape} and {owner.shape}")
    if not (np.isfinite(margin) and margin >= 0):
        raise ConfigError(f"local_particles: the margin must be finite and >= 0, got {margin}")
    own = np.flatnonzero(owner == rank)
    keep = owner == rank
    lo, hi = boxes[:, :3], boxes[:, 3:]
    for p in own:  # O(own x all): a rank's few hundred particles against the sample
        keep |= np.all(lo <= hi[p] + margin, axis=1) & np.all(hi >= lo[p] - margin, axis=1)
    return np.flatnonzero(keep)
