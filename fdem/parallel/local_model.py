"""Which particles a rank's model holds when each rank meshes only its own (docs/parallel.md,
"Ghost elements"): the split of a sample's particles before anything is meshed. The other
ranks' contact elements near a rank's particles come to it as ghost copies at every search
(contact::Driver::set_ghost_elements), so its model needs no other particle.
"""

from __future__ import annotations

import numpy as np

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
