"""`fdem triaxial` (fdem.experiments.triaxial) on the committed tiny sample (tests/data/tiny_sample,
19 particles written by `fdem sample --preset tiny`), made short: a coarse breakable mesh, a
softer rock (larger steps), 0.2 MPa, consolidation bounded in time, shearing to 0.2 %.

Asserted: the energy balance of the whole run (Eq. 17 with the membrane, the pressure and the
platens) closes within 1 % of W; no particle node crosses the membrane; the stages and their
checkpoints; a run killed in the shearing and resumed from its checkpoint writes a history
bitwise equal to the uninterrupted one; 1 and 2 threads give the same history; the enclosed
volume is exact for a prism; bad input is one clear error, exit 2, no result."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from fdem import cli, config
from fdem.errors import InstabilityError
from fdem.experiments import triaxial
from fdem.physics import membrane as membrane_mod

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "tiny_sample"
SHORT = [f'triaxial.sample="{SAMPLE}"', "specimen.h=0.02", "material.E=6e9", "triaxial.pressure=2e5",
         "triaxial.pressure_ramp=1e-4", "triaxial.consolidation_max_time=3e-4", "triaxial.checkpoint_minutes=0",
         "shear.strain_rate=20", "shear.max_strain=0.002", "shear.ramp_strain=5e-4", "shear.start_strain=0", "shear.history_strain=2e-4",
         "shear.field_strain=0.001", "shear.snapshot_strains=[0.0, 0.002]"]


def load(threads: int, extra=()):
    return config.load(triaxial.SCHEMA, None, SHORT + [f"run.threads={threads}", *extra], 1)


def history(folder: Path) -> tuple[list, np.ndarray]:
    lines = (folder / "history.csv").read_text().splitlines()
    return lines[0].split(","), np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


class Kill(Exception):
    pass


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("triaxial")
    out = {}
    out["one"] = (base / "one", triaxial.TriaxialTest(load(1, ["triaxial.checkpoints_kept=2"])).run(base / "one", progress=False))
    out["two"] = (base / "two", triaxial.TriaxialTest(load(2)).run(base / "two", progress=False))

    def kill_in_shear(run, row):  # an interruption in the middle of the shearing
        if row["stage"] == 1 and row["eps_a"] > 0.0008:
            raise Kill

    killed = base / "killed"
    with pytest.raises(Kill):
        triaxial.TriaxialTest(load(1)).run(killed, progress=False, observers=[kill_in_shear])
    out["killed_partial"] = (killed / "history.csv.partial").read_text()
    out["resumed"] = (killed, triaxial.TriaxialTest(load(1)).run(killed, progress=False, resume=True))
    return out


def test_short_breakable_run_balances_its_energy_and_keeps_the_grains_inside(runs):
    folder, s = runs["one"]
    names, h = history(folder)
    col = {n: h[:, i] for i, n in enumerate(names)}
    W = np.abs(col["W_J"]).max()
    assert W > 0 and np.max(np.abs(col["energy_residual"])) < 0.01  # relative to W (Eq. 17)
    assert abs(s["energy_residual_max"]) < 0.01
    assert np.all(col["membrane_contact_crossed"] == 0)
    # the pressure reached p and stayed; consolidation then shearing; strain to the target
    assert col["sigma_3_Pa"][-1] == pytest.approx(2e5, rel=1e-12)
    stages = col["stage"]
    assert stages[0] == 0 and stages[-1] == 1 and np.all(np.diff(stages) >= 0)
    assert col["eps_a"][-1] >= 0.002 and np.all(col["eps_a"][stages == 0] == 0)
    assert s["eps_a_end"] >= 0.002 and np.isfinite(s["q_peak_Pa"])
    # the pressure's work: W_confining = int p dV of the volume it encloses
    assert col["W_confining_J"][-1] > 0
    for f in ("summary.json", "history.csv", "stress_strain.png", "breakage.png", "energy_increments.png",
              "checkpoint.h5", "checkpoint.after-consolidate.h5", "config.toml", "membrane.pvd"):
        assert (folder / f).is_file(), f
    # the consolidation's outcome agrees with its criterion at the stage's last row (bounded at 0.3 ms)
    last = np.flatnonzero(stages == 0)[-1]
    met = abs(col["sigma_1_Pa"][last] / 2e5 - 1) < 0.01 and col["Ek_over_W"][last] < 1e-3
    outcome = json.loads((folder / "summary.json").read_text())["consolidation_outcome"]
    assert outcome == ("consolidated" if met else "time bound")
    if not met:
        assert s["consolidation_time_s"] == pytest.approx(3e-4, rel=1e-3)
    # the wall-time split: every term of the loop, the bulk sweep with the update, Python; each
    # part positive (the terms' computes outside the advances are booked out of Python, not out of
    # the bulk) and the advances inside the wall time
    split = s["cost_split_s"]
    assert set(split["terms"]) == {"cohesive", "contact", "membrane", "membrane_contact", "pressure"}
    assert min(split["terms"].values()) > 0 and split["bulk_and_update"] > 0 and split["python"] > 0
    assert split["bulk_and_update"] < s["advance_wall_s"] < s["wall_s"]
    # the mass scaling of the slivers (specimen.mass_scaling_quantile = 0.99) is reported
    assert s["mass_scaling_quantile"] == 0.99 and 0 < s["added_mass_fraction"] < 0.01
    # and the step came from the assembled estimate, never above the bounds'
    assert s["step_estimate"] == "assembled" and s["lanczos_converged"]
    assert s["omega2_max_per_s2"] <= s["omega2_bounds_per_s2"]
    # the grains' and fragments' volumes (size distributions before and after): the same solid volume
    assert len(s["particle_volumes_m3"]) == 19 and len(s["fragment_volumes_m3"]) >= 19
    assert sum(s["fragment_volumes_m3"]) == pytest.approx(sum(s["particle_volumes_m3"]), rel=1e-12)
    # where the breakage lies: the band of largest non-affine grain displacement holds a quarter of the volume
    band = s["shear_band"]
    assert 0.25 <= band["band_volume_fraction"] < 0.5 and 1 <= band["band_grains"] < 19
    assert band["broken_cie"] == s["broken_cie"]


def test_unbreakable_run_from_the_same_packing_has_no_cohesive_elements_and_balances(tmp_path, runs):
    folder = tmp_path / "unbreakable"
    s = triaxial.TriaxialTest(load(1, ['cohesive.breakable="none"'])).run(folder, progress=False)
    names, h = history(folder)
    col = {n: h[:, i] for i, n in enumerate(names)}
    assert s.get("n_cie", 0) == 0 and np.all(col["broken_cie"] == 0) and np.all(col["Ed_J"] == 0)
    assert "cohesive" not in s["cost_split_s"]["terms"]
    assert abs(s["energy_residual_max"]) < 0.01 and np.all(col["membrane_contact_crossed"] == 0)
    assert col["eps_a"][-1] >= 0.002
    # the same grains, meshed alike: as many tets as the breakable run
    (_, b) = runs["one"]
    assert s["n_cells"] == b["n_cells"] and b["n_cie"] > 0


def test_a_membrane_folded_through_the_sample_stops_the_run_with_an_error_and_no_result(tmp_path):
    # the guard reads the last history row: an observer makes the enclosed volume fall below
    # 90 % of the grains' (as the tiny 0.4 MPa run's did at eps_a = 9 %, docs/triaxial.md)
    def fold(run, row):
        if row["stage"] == 1 and row["eps_a"] > 0.0008:
            row["void_ratio"] = triaxial.FOLDED_VOID_RATIO - 0.01

    folder = tmp_path / "folded"
    with pytest.raises(InstabilityError, match="membrane folded into the sample"):
        triaxial.TriaxialTest(load(1)).run(folder, progress=False, observers=[fold])
    assert not (folder / "summary.json").exists() and not (folder / "history.csv").exists()
    assert "membrane folded" in (folder / "error.txt").read_text()


def test_the_membrane_confinement_number_is_reported_and_a_thin_membrane_is_warned_of(runs):
    # Pi = p d50 / (mu0 t0), mu0 = 1/2 sum mu_p alpha_p of the default Ogden rubber = 422.5 kPa
    (_, s) = runs["one"]
    d50 = triaxial.sample_mod.load(SAMPLE).d50
    assert s["membrane_confinement_number"] == pytest.approx(2e5 * d50 / (422.5e3 * 2e-3), rel=1e-12)
    assert 4.0 < s["membrane_confinement_number"] < membrane_mod.CONFINEMENT_NUMBER_LIMIT
    thin = 2e5 * d50 / (422.5e3 * membrane_mod.CONFINEMENT_NUMBER_LIMIT) * 0.9  # 10 % thinner than the limit's
    with pytest.warns(UserWarning, match=r"confinement number p d50 / \(mu0 t0\) = 8\.9 > 8: .* membrane.thickness >= 1\.09e-03 m"):
        test = triaxial.TriaxialTest(load(1, [f"membrane.thickness={thin!r}"]))
    assert test.confinement == pytest.approx(membrane_mod.CONFINEMENT_NUMBER_LIMIT / 0.9, rel=1e-12)


def test_killed_and_resumed_run_writes_the_same_history_bit_for_bit(runs):
    (f1, _), (fr, _) = runs["one"], runs["resumed"]
    assert "\n" in runs["killed_partial"]  # it had written rows of its own before it was killed
    assert (fr / "history.csv").read_text() == (f1 / "history.csv").read_text()


def test_earlier_checkpoints_are_kept_and_a_run_taken_up_from_one_ends_as_the_uninterrupted_run(runs, tmp_path):
    """triaxial.checkpoints_kept = 2 (a checkpoint at every history row here): the two that the
    last ones replaced are kept, the older further down the list; the run taken up again from the
    newer (a copy of its folder with that file as its checkpoint) writes the history of the run
    that never stopped."""
    import h5py

    f1, _ = runs["one"]
    steps = []
    for name in ("checkpoint.earlier-2.h5", "checkpoint.earlier-1.h5", "checkpoint.h5"):
        with h5py.File(f1 / name, "r") as f:
            steps.append(json.loads(f.attrs["state"])["rows"][-1]["steps"])
    assert steps[0] < steps[1] < steps[2] and not (f1 / "checkpoint.earlier-3.h5").exists()
    again = tmp_path / "again"
    shutil.copytree(f1, again)
    for name in ("history.csv", "summary.json"):
        (again / name).unlink()
    shutil.copyfile(f1 / "checkpoint.earlier-1.h5", again / "checkpoint.h5")
    triaxial.TriaxialTest(load(1)).run(again, progress=False, resume=True)
    assert (again / "history.csv").read_text() == (f1 / "history.csv").read_text()


def test_one_and_two_threads_give_the_same_history(runs):
    (f1, _), (f2, _) = runs["one"], runs["two"]
    assert (f2 / "history.csv").read_text() == (f1 / "history.csv").read_text()


def test_enclosed_volume_of_a_prism_is_exact():
    mesh = membrane_mod.cylinder_membrane(0.02, 0.05, z0=0.01, n_theta=12, n_z=5)
    V, A = triaxial.enclosed_volume(mesh.X, mesh.triangles, mesh.bottom, mesh.top)
    n, R, H = 12, 0.02, 0.05
    assert V == pytest.approx(0.5 * n * R * R * np.sin(2 * np.pi / n) * H, rel=1e-13)
    assert A == pytest.approx(n * 2 * R * np.sin(np.pi / n) * H, rel=1e-13)
    # a rigid motion and a shear of the prism keep its volume
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    x = mesh.X @ np.array([[1, 0, 0], [0, 1, 0], [0.3, -0.2, 1.0]]).T @ q.T + [0.1, -0.2, 0.3]
    V2, _ = triaxial.enclosed_volume(x, mesh.triangles, mesh.bottom, mesh.top)
    assert V2 == pytest.approx(V, rel=1e-12)


def corrupt_sample(tmp_path) -> Path:
    folder = tmp_path / "bad_sample"
    shutil.copytree(SAMPLE, folder)
    text = (folder / "sample.json").read_text()
    (folder / "sample.json").write_text(text[: len(text) // 2])
    return folder


@pytest.mark.parametrize("setting, message", [
    ("triaxial.pressure=0", "triaxial.pressure"),
    ("triaxial.pressure=-1e5", "triaxial.pressure"),
    ("membrane.thickness=0", "membrane.thickness"),
    ("membrane.ogden_mu=[-0.63e6, 0.0012e6, -0.01e6]", "initial shear modulus"),
    ("shear.max_strain=1.0", "shear.max_strain"),
    ('triaxial.sample="/nonexistent/sample"', "not found"),
    ("corrupt", "not valid JSON"),
])
def test_bad_input_is_one_clear_error_and_no_result(tmp_path, capsys, setting, message):
    if setting == "corrupt":
        setting = f'triaxial.sample="{corrupt_sample(tmp_path)}"'
    out = tmp_path / "out"
    sets = [a for s in SHORT for a in ("--set", s)] + ["--set", setting]
    assert cli.main(["triaxial", *sets, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1
    assert not (out / "summary.json").exists() and not (out / "history.csv").exists()


def test_resume_with_another_config_or_without_a_checkpoint_is_refused(runs, tmp_path, capsys):
    folder = tmp_path / "copy"
    shutil.copytree(runs["one"][0], folder)
    sets = [a for s in SHORT for a in ("--set", s)]
    assert cli.main(["triaxial", *sets, "--set", "triaxial.pressure=3e5", "--out", str(folder), "--resume",
                     "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "checkpoint" in err and "Traceback" not in err and err.count("\n") == 1
    assert cli.main(["triaxial", *sets, "--out", str(tmp_path / "empty"), "--resume", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "nothing to resume" in err and err.count("\n") == 1


def test_the_demo_triaxial_config_is_valid_and_confines_the_demo_sample():
    # demos/triaxial_demo.toml on a sample with the demo sample's d50 (18.3 mm, docs/triaxial.md)
    cfg = config.load(triaxial.SCHEMA, Path(__file__).resolve().parents[2] / "demos" / "triaxial_demo.toml",
                      [f'triaxial.sample="{SAMPLE}"'], None)
    assert (cfg["specimen"]["h"], cfg["membrane"]["thickness"], cfg["triaxial"]["pressure"]) == (0.008, 0.005, 8e5)
    pi = membrane_mod.confinement_number(cfg["membrane"], cfg["triaxial"]["pressure"], 0.0183)
    assert pi == pytest.approx(6.93, abs=0.01) and pi < membrane_mod.CONFINEMENT_NUMBER_LIMIT


def test_a_run_started_from_another_runs_consolidated_sample_shears_it_with_its_own_settings(runs, tmp_path, capsys):
    src = runs["one"][0]
    # the same shear settings: the history of the run that consolidated it, bit for bit
    same = tmp_path / "same"
    s = triaxial.TriaxialTest(load(1)).run(same, progress=False, start_from=src)
    assert (same / "history.csv").read_text() == (src / "history.csv").read_text()
    assert s["started_from"]["checkpoint"] == str((src / "checkpoint.after-consolidate.h5").resolve())
    # twice the strain rate: the consolidation's rows, then a shearing of its own at 40 1/s
    other = tmp_path / "other"
    triaxial.TriaxialTest(load(1, ["shear.strain_rate=40", "shear.max_strain=0.0012"])).run(
        other, progress=False, start_from=src / "checkpoint.after-consolidate.h5")
    cols, h = history(other)
    _, h1 = history(src)
    stage, t, ea = cols.index("stage"), cols.index("time_s"), cols.index("eps_a")
    n0 = int((h1[:, stage] == 0).sum())
    assert n0 > 3 and np.array_equal(h[:n0], h1[:n0])
    assert h[-1, ea] >= 0.0012
    rate = lambda a: (a[-1, ea] - a[-2, ea]) / (a[-1, t] - a[-2, t])  # past the smooth start
    assert rate(h) == pytest.approx(40.0, rel=0.02) and rate(h1) == pytest.approx(20.0, rel=0.02)
    # refused, one clear line each: a change outside [shear], a checkpoint that is not a consolidated
    # sample, and --resume with --start-from
    sets = [a for s in SHORT for a in ("--set", s)]
    for extra, message in ((["--set", "triaxial.pressure=3e5", "--start-from", str(src)], "triaxial.pressure"),
                           (["--start-from", str(src / "checkpoint.h5")], "not a consolidated sample"),
                           (["--start-from", str(src), "--resume"], "give one of them")):
        out = tmp_path / "refused"
        assert cli.main(["triaxial", *sets, *extra, "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and err.count("\n") == 1
        assert not (out / "summary.json").exists()


def test_a_slow_start_shears_at_its_rate_to_start_strain_then_at_the_shearing_rate(runs, tmp_path):
    # shear.start_strain: the first 0.1 % at a quarter of the rate (where E_i is measured), then a
    # rise to 20 1/s as long as the first one (1e-4 s: 0.125 % of strain)
    out = tmp_path / "slow"
    s = triaxial.TriaxialTest(load(1, ["shear.start_strain=1e-3", "shear.start_rate_factor=0.25", "shear.max_strain=0.0028"])).run(
        out, progress=False, start_from=runs["one"][0])
    cols, h = history(out)
    stage, t, ea, inert, pm = (cols.index(c) for c in ("stage", "time_s", "eps_a", "inertial_number", "p_Pa"))
    sh = h[h[:, stage] == 1]
    rate = np.diff(sh[:, ea]) / np.diff(sh[:, t])
    mid = (sh[1:, ea] > 4e-4) & (sh[:-1, ea] > 3e-4) & (sh[1:, ea] < 9e-4)  # past the first ramp, before the second
    late = sh[:-1, ea] > 2.3e-3
    assert mid.sum() >= 3 and late.sum() >= 1
    assert rate[mid] == pytest.approx(5.0, rel=0.02) and rate[late] == pytest.approx(20.0, rel=0.02)
    assert sh[-1, ea] >= 0.0028 and s["eps_a_end"] >= 0.0028
    # the inertial number I = eps_dot d50 sqrt(rho / p) follows the actual rate
    scaled = sh[1:, inert] * np.sqrt(sh[1:, pm])  # = eps_dot d50 sqrt(rho)
    assert scaled[mid].mean() / scaled[late].mean() == pytest.approx(0.25, rel=0.03)
    with pytest.raises(Exception, match="shorter than its smooth start"):
        load(1, ["shear.start_strain=2e-4"])  # ramp_strain is 5e-4
    with pytest.raises(Exception, match="give shear.start_strain = 0"):
        load(1, ["shear.start_strain=2e-3"])  # SHORT shears to 0.2 %


def test_a_shearing_too_short_to_analyse_has_nan_in_its_summary(runs, tmp_path, capsys):
    # fewer than 5 history rows of shearing: the shear keys are there, nan, with the reason; the
    # command still prints its last lines (it failed with a KeyError before)
    sets = [a for s in SHORT for a in ("--set", s)] + ["--set", "shear.max_strain=0.0002", "--set", "shear.ramp_strain=0.0001",
                                                      "--set", "shear.snapshot_strains=[0.0]"]
    out = tmp_path / "short"
    assert cli.main(["triaxial", *sets, "--seed", "1", "--set", "run.threads=1", "--start-from", str(runs["one"][0]), "--out", str(out),
                     "--no-progress"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["shear_analysis"].startswith("not analysed") and s["q_peak_Pa"] == "nan" and s["E_50_Pa"] == "nan"  # write_json
    assert "q_peak nan MPa" in capsys.readouterr().out


def test_bench_ranks_measures_the_steps_after_a_runs_checkpoint(runs):
    # `fdem bench-ranks --checkpoint` (a benchmark: nothing timed is asserted) starts from the
    # state the run ended in, not from the installation, and reports that state's couples
    from mpi4py import MPI

    from fdem.tools import bench_ranks

    folder, s = runs["one"]
    res = bench_ranks.measure(load(1), 6, MPI.COMM_SELF, checkpoint=folder / "checkpoint.h5", warmup=4, search=True)
    rank = res["per_rank"][0]
    assert res["steps_done"] == s["steps"] + 4 + 6 + 1  # the checkpoint's steps, warm-up, measured, after the migration's searches
    assert res["time_s"] > s["time_s"]
    assert rank["contact_searches"] == 0 and rank["exact_tests_per_step"] > 0 and rank["contact_touching"] > 0
    assert sum(rank["membrane_contact"][k] for k in rank["membrane_contact"] if k.startswith("touching")) > 0
    assert rank["maxrss_MB"] > 0 and set(rank["terms_s"]) >= {"contact", "membrane", "membrane_contact", "pressure", "cohesive"}
