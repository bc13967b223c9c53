"""fdem.parallel.local_model: the split of a sample before meshing, on the tiny sample."""

from pathlib import Path

import numpy as np
import pytest

from fdem.errors import ConfigError
from fdem.parallel.local_model import estimated_tets, split_sample
from fdem.samples import sample as sample_mod

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "tiny_sample"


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
