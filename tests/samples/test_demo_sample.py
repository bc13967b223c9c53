"""The packed demo sample kept in the repository (demos/sample-demo, `fdem sample --preset demo`):
the triaxial demos start from it instead of packing for an hour. These tests say when it no
longer is what the demo preset makes."""
import json
from pathlib import Path

import pytest

from fdem import config
from fdem.experiments import sample as sample_exp
from fdem.samples import sample as sample_mod

DEMO = Path(__file__).resolve().parents[2] / "demos" / "sample-demo"


@pytest.fixture(scope="module")
def demo():
    return sample_mod.load(DEMO)


def test_the_kept_demo_sample_was_packed_with_the_demo_preset_of_this_code(demo):
    cfg = config.load(sample_exp.SCHEMA, None, ['sample.preset="demo"'], None)
    kept = demo.info["config"]
    for section in ("sample", "packing", "material"):
        assert kept[section] == cfg[section], f"demos/sample-demo is stale in [{section}]: pack it again (docs/sample.md)"
    assert kept["run"]["seed"] == cfg["run"]["seed"]


def test_the_kept_demo_sample_is_packed_without_overlaps_inside_its_container(demo):
    assert len(demo) == demo.info["counts"]["particles"] == 182
    assert demo.largest_overlap() == 0.0  # the separating-axis test: every pair apart, every hull inside
    packing = demo.info["packing"]
    assert packing["largest_overlap_m"] == 0.0
    # the void ratio the packing recorded is that of the hulls in the container as kept
    recorded = json.loads((DEMO / "sample.json").read_text())["void_ratio"]
    assert demo.void_ratio == pytest.approx(recorded, rel=1e-12)
    assert 0.5 < recorded < 0.7
