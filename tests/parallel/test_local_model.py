"""fdem.parallel.local_model: the split of a sample before meshing and the particles a rank's
model holds (its own and their halo), on synthetic boxes with known answers and on the tiny
sample."""

from pathlib import Path

import numpy as np
import pytest

from fdem.errors import ConfigError
from fdem.parallel.local_model import estimated_tets, local_particles, particle_boxes, split_sample
from fdem.samples import sample as sample_mod

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "tiny_sample"


def test_the_halo_holds_the_particles_whose_boxes_come_within_the_margin():
    # unit boxes along x at 0, 1.5, 3, 4.6: gaps 0.5, 0.5, 0.6; one more beside the first in y
    lo = np.array([[0.0, 0, 0], [1.5, 0, 0], [3.0, 0, 0], [4.6, 0, 0], [0.0, 1.2, 0]])
    boxes = np.hstack([lo, lo + 1.0])
    owner = np.array([0, 1, 1, 1, 1])
    assert local_particles(boxes, owner, 0, 0.0).tolist() == [0]
    assert local_particles(boxes, owner, 0, 0.2).tolist() == [0, 4]
    assert local_particles(boxes, owner, 0, 0.5).tolist() == [0, 1, 4]
    assert local_particles(boxes, owner, 1, 0.5).tolist() == [0, 1, 2, 3, 4]
    assert local_particles(boxes, np.array([0, 0, 1, 1, 0]), 1, 0.55).tolist() == [1, 2, 3]  # 2-3 at 0.6: own anyway
    with pytest.raises(ConfigError, match="margin"):
        local_particles(boxes, owner, 0, -1.0)
    with pytest.raises(ConfigError, match="one owner each"):
        local_particles(boxes, owner[:3], 0, 0.1)


def test_the_split_before_meshing_balances_the_estimated_tets_and_is_the_same_every_time():
    sample = sample_mod.load(SAMPLE)
    w = estimated_tets(sample, 0.5, h_relative=True)
    np.testing.assert_allclose(w, [h.volume / (0.5 * h.d_eq) ** 3 for h in sample.hulls])
    for n in (2, 3):
        owner = split_sample(sample, n, 0.5, h_relative=True)
        assert set(owner.tolist()) == set(range(n))
        share = np.bincount(owner, weights=w) / w.sum()
        assert share.max() < 1.0 / n + 0.15  # 19 particles: whole particles, not exact shares
        np.testing.assert_array_equal(owner, split_sample(sample, n, 0.5, h_relative=True))
    with pytest.raises(ConfigError):
        split_sample(sample, 40, 0.5, h_relative=True)


def test_the_boxes_of_the_placed_particles_hold_their_meshes():
    sample = sample_mod.load(SAMPLE)
    boxes = particle_boxes(sample)
    mesh = sample.mesh(0.5, order=1, h_relative=True)
    X = np.asarray(mesh.mesh.geometry.x)
    from fdem.fem import dolfinx_backend as backend

    v = backend.cell_vertices(mesh.mesh)
    for p in range(mesh.n_particles):
        x = X[v[mesh.particle_of_cell == p].ravel()]
        assert np.all(x >= boxes[p, :3] - 1e-12) and np.all(x <= boxes[p, 3:] + 1e-12)
