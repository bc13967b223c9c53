"""fdem.analysis.shear_band: an affine deformation has no non-affine displacement; a slip on a
plane through a homogeneously strained cloud puts the grains next to the plane in the band;
breakage placed in those grains shows as a concentration above 1, breakage spread evenly as ~1."""
import numpy as np
import pytest

from fdem.analysis import shear_band as sb
from fdem.errors import ConfigError


def cloud(n=2000, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, 3))


def test_an_affine_map_has_no_non_affine_displacement():
    x0 = cloud()
    F = np.array([[1.01, 0.02, 0.0], [0.0, 0.99, 0.01], [0.0, 0.0, 0.95]])
    r = sb.non_affine_displacement(x0, x0 @ F.T + [0.1, -0.2, 0.0])
    assert r.max() < 1e-12


def test_a_slip_plane_is_found_and_breakage_there_is_concentrated():
    x0 = cloud()
    s = x0[:, 0] + x0[:, 2]  # distance to the inclined plane x + z = 0, times sqrt 2
    x1 = x0 * [1.0, 1.0, 0.98]
    x1[:, 0] += 0.05 * np.tanh(s / 0.1)  # slip across a band of half-width ~0.1 / sqrt 2 about the plane
    v = np.ones(len(x0))
    band = sb.band_grains(sb.non_affine_displacement(x0, x1, v), v, 0.25)
    assert band.sum() == pytest.approx(0.25 * len(x0), abs=2)
    near = np.abs(s) < np.quantile(np.abs(s), 0.25)
    assert np.mean(near[band]) > 0.6  # most of the band lies next to the plane
    broken_in = near.astype(float)  # breakage only next to the plane
    out = sb.breakage_in_band(broken_in, band, v)
    assert out["concentration"] > 2.4 and out["band_volume_fraction"] == pytest.approx(0.25, abs=1e-3)
    even = sb.breakage_in_band(np.ones(len(x0)), band, v)
    assert even["concentration"] == pytest.approx(1.0, abs=1e-9)


def test_bad_input_is_refused():
    with pytest.raises(ConfigError):
        sb.non_affine_displacement(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ConfigError):
        sb.band_grains(np.ones(5), np.ones(5), share=1.5)
