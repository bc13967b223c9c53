"""The correlated strength field (fdem.physics.strength_field): the sampled field has the
lognormal's mean and CoV and the squared-exponential correlation at the given length; the same
seed gives the same field; a breakable model takes its strengths from it at the CIE centroids."""
import math

import numpy as np
import pytest

from fdem.geometry import meshing
from fdem.physics import bulk, strength_field
from fdem.physics.cohesive import COHESIVE

MAT = {"law": "neo-hookean", "E": 40e9, "nu": 0.2, "rho": 2700.0}


def test_field_statistics_match_the_parameters():
    L = 0.004
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 0.2, size=(20000, 3))  # a box of 50 correlation lengths
    f = strength_field.lognormal_field(pts, 6e6, 0.5, L, seed=11)
    assert f.mean() == pytest.approx(6e6, rel=0.03)
    assert f.std() / f.mean() == pytest.approx(0.5, rel=0.06)
    # correlation of ln f at lags 0.5 L, L, 2 L, 3 L against exp(-r^2/(2 L^2))
    z = np.log(f)
    z = (z - z.mean()) / z.std()
    d = rng.normal(size=(len(pts), 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    for lag in (0.5, 1.0, 2.0, 3.0):
        q = strength_field.lognormal_field(pts + lag * L * d, 6e6, 0.5, L, seed=11)
        zq = (np.log(q) - np.log(f).mean()) / np.log(f).std()
        rho = float(np.mean(z * zq))
        print(f"[ measured ] lag {lag} L: correlation {rho:.3f} (exp(-lag^2/2) = {math.exp(-lag * lag / 2):.3f})")
        assert rho == pytest.approx(math.exp(-lag * lag / 2), abs=0.05)


def test_same_seed_same_field_other_seed_another():
    pts = np.random.default_rng(1).uniform(0, 0.05, size=(500, 3))
    a = strength_field.lognormal_field(pts, 6e6, 0.3, 0.01, seed=4)
    assert np.array_equal(a, strength_field.lognormal_field(pts, 6e6, 0.3, 0.01, seed=4))
    assert not np.allclose(a, strength_field.lognormal_field(pts, 6e6, 0.3, 0.01, seed=5))


def test_a_breakable_model_draws_from_the_field_whatever_the_cie_numbering():
    pm = meshing.generate_box([0.04, 0.04, 0.04], 0.01, order=1)
    coh = {**COHESIVE.defaults(), "enabled": True, "ft_cov": 0.5, "correlation_length": 0.01}
    strengths = {}
    for numbering in ("facet", "cell"):
        _, cm = bulk.build_breakable_model(pm, 1, MAT, {**coh, "numbering": numbering}, seed=3)
        strengths[numbering] = dict(zip(map(tuple, np.sort(cm.cells, axis=1)), cm.ft))  # a CIE by its two cells
    assert strengths["facet"] == strengths["cell"]
    ft = np.array(list(strengths["cell"].values()))
    assert ft.std() / ft.mean() > 0.2  # the field varies over the 40 mm box
