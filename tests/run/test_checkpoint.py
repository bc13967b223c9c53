"""Checkpoints of the solver and its terms (cohesive elements, contact, platens): a solver
built the same way and loaded from a saved state continues bitwise identically; a state of
another model is refused with a clear error."""

import numpy as np
import pytest

from fdem import config
from fdem.experiments.explicit_run import CONTACT_RUN
from fdem.run.driver import Run

FAST = ["mesh.h=0.02", "mesh.order=1", "mesh.layout=\"broken\"", "cohesive.enabled=true", "cohesive.ft_mean=2e6",
        "platens.top.velocity=[0,0,-2.0]"]


def build(extra=()):
    return Run.from_config(config.load(CONTACT_RUN, overrides=FAST + list(extra)))


@pytest.mark.parametrize("synced", [True, False], ids=["after-a-history-row", "right-after-advance"])
def test_a_restored_run_continues_bitwise_identically(synced):
    a = build()
    for _ in range(500):  # loaded until CIEs break and contact pairs form (bounded: a regression fails, not hangs)
        if a.cohesive.elements.n_broken:
            break
        a.solver.advance(200)
    assert a.cohesive.elements.n_broken > 0
    a.solver.advance(200)
    if synced:
        a.solver.energies()  # the terms computed at x_n, as when a history row was written
    state = a.solver.save()
    tests0 = a.contact.driver.stats()["exact_tests"]
    a.solver.advance(700)
    ref_x, ref_e = np.array(a.solver.x), a.solver.energies()
    tests_a = a.contact.driver.stats()["exact_tests"] - tests0
    assert a.cohesive.elements.n_broken > 0 and ref_e["terms"]["contact"]["stored"] > 0
    b = build()
    b.solver.load(state)
    b.solver.advance(700)
    assert np.array_equal(np.array(b.solver.x), ref_x)
    assert b.solver.energies() == ref_e
    assert np.array_equal(np.asarray(b.cohesive.elements.broken), np.asarray(a.cohesive.elements.broken))
    # the pairs' distance bounds come with the state: the restored run tests exactly the pairs the
    # uninterrupted one does (without them it tested every listed pair until its next search)
    assert tests_a > 0 and b.contact.driver.stats()["exact_tests"] == tests_a


def test_a_state_of_another_model_is_refused():
    state = build().solver.save()
    other = build(["mesh.h=0.025"])
    with pytest.raises(ValueError, match="checkpoint: section 'solver' was written for size"):
        other.solver.load(state)
    with pytest.raises(ValueError, match="truncated"):
        build().solver.load(state[:-10])


def test_differing_keys_counts_a_parameter_added_since_at_its_default_as_the_same():
    from fdem.config import differing_keys

    old = '[a]\nx = 1.0\n[b]\ny = "u"\n'
    new_default = '[a]\nx = 1.0\nz = 0.0\n[b]\ny = "u"\n'
    new_changed = '[a]\nx = 1.0\nz = 2.0\n[b]\ny = "v"\n'
    defaults = {"a": {"x": 1.0, "z": 0.0}, "b": {"y": "u"}}
    assert differing_keys(old, new_default) == ["a.z"]  # without the schema: a new key is a difference
    assert differing_keys(old, new_default, defaults=defaults) == []
    assert differing_keys(old, new_changed, defaults=defaults) == ["a.z", "b.y"]
    assert differing_keys(old, new_changed, ignore={("b",)}, defaults=defaults) == ["a.z"]


def test_a_checkpoint_of_another_layout_is_refused_by_name(tmp_path):
    from fdem.errors import ConfigError
    from fdem.run import checkpoint

    path = checkpoint.write(tmp_path / "checkpoint.h5", b"\x00" * 16, {"step": 1}, "x = 1\n")
    assert checkpoint.read(path).state == {"step": 1}
    import h5py
    with h5py.File(path, "r+") as f:
        f.attrs["format"] = "fdem-checkpoint-1"
    with pytest.raises(ConfigError, match="layout 'fdem-checkpoint-1' of another fdem version; this one reads 'fdem-checkpoint-6'"):
        checkpoint.read(path)
    with h5py.File(path, "r+") as f:
        f.attrs["format"] = "something else"
    with pytest.raises(ConfigError, match="not an fdem checkpoint"):
        checkpoint.read(path)
