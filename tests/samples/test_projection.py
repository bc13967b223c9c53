"""`fdem sample --dry-run` (fdem.samples.projection) against the breakable demo triaxial it is
calibrated on (docs/triaxial.md: the demo sample, P1 at h = 8 mm, 22,213 tets, 35,529 CIEs,
dt 2.725e-8 s, ~17 steps/s on one core, 920 MB resident): the counts come from meshing a few
drawn hulls, not from that sample, and must land near its numbers; the steps follow the
triaxial test's own duration (the slow start included)."""
import pytest

from fdem import config
from fdem.experiments import sample as sample_exp
from fdem.samples import projection


def test_the_demo_projection_lands_on_the_measured_demo_triaxial():
    cfg = config.load(sample_exp.SCHEMA, None, ['sample.preset="demo"', "sample.mesh_order=1", "sample.mesh_h=0.008"], 0)
    p = projection.project(cfg)
    assert p["tets"] == pytest.approx(22213, rel=0.1) and p["cies"] == pytest.approx(35529, rel=0.1)
    assert 7e5 < p["steps"] < 9e5  # 730,000 measured without the slow start, which adds ~10 %
    assert p["memory_GB"] == pytest.approx(0.92, rel=0.1)
    assert p["core_hours"] == pytest.approx(p["steps"] / 17.0 / 3600, rel=0.1)
    # P2 at the same h: more memory and cost per tet (the bulk and CIEs of 10-node tets)
    assert projection.BYTES_PER_TET[2] > projection.BYTES_PER_TET[1]
    assert projection.COST_PER_TET_STEP[2] > projection.COST_PER_TET_STEP[1]
