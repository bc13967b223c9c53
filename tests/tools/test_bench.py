"""`fdem bench`'s whole-run cases (fdem.tools.bench): the crushing model's cost split has every
part and the same doubles on one and two threads; the stable-step case finds the assembled step
longer than the bounds' for the crushing model and never shorter."""

from fdem.tools import bench


def test_crushing_case_splits_the_step_and_threads_agree():
    rows = bench.bench_crushing(threads=(1, 2), steps=40, log=None)
    assert [r["threads"] for r in rows] == [1, 2]
    for r in rows:
        assert r["bitwise_identical_threads"]
        assert r["cohesive_s"] > 0 and r["contact_s"] > 0 and r["bulk_and_update_s"] > 0
        assert r["broad_phase_s"] + r["narrow_phase_s"] <= r["contact_s"] * (1 + 1e-9)

def test_time_step_case_gains_on_the_crushing_model_and_never_loses():
    rows = {r["case"]: r for r in bench.bench_time_step(log=None)}
    assert rows["time_step_crushing"]["dt_gain"] > 1.05  # measured 1.099
    assert all(r["dt_gain"] >= 1.0 for r in rows.values())
    assert all(r["lanczos_iterations"] > 0 for r in rows.values())
