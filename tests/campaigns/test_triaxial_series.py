"""`fdem triaxial-series` (fdem.campaigns.triaxial_series) on the committed tiny sample, made
short as in tests/experiments/test_triaxial_experiment.py: two unbreakable pressures, the
breakable base case and a rate study that shears the base case's consolidated sample.

Asserted: the plan of a series (names, shared runs, the rate study's source); a series killed
in its second run and resumed writes the same series.csv, fits and histories as the same series
run uninterrupted on 2 MPI ranks (each run is deterministic: tests/run/test_determinism.py);
the rate study starts from the base case's consolidation and shears twice as fast; the table's
numbers are those of fdem.analysis.triaxial.summarize of each history; bad input is one clear
error."""
import json
from pathlib import Path

import numpy as np
import pytest

from fdem import cli, config
from fdem.analysis import triaxial as tx
from fdem.analysis import triaxial_series as ts
from fdem.campaigns import triaxial_series as series
from fdem.errors import ConfigError
from fdem.experiments import triaxial
from mpi_run import mpirun

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "tiny_sample"
SHORT = [f'triaxial.sample="{SAMPLE}"', "specimen.h=0.02", "material.E=6e9", "triaxial.pressure_ramp=1e-4",
         "triaxial.consolidation_max_time=3e-4", "triaxial.checkpoint_minutes=0", "shear.strain_rate=20",
         "shear.max_strain=0.002", "shear.ramp_strain=5e-4", "shear.start_strain=0", "shear.history_strain=2e-4", "shear.field_strain=0",
         "shear.snapshot_strains=[]", "run.threads=1",
         "series.pressures=[2e5, 3e5]", 'series.kinds="unbreakable"', "series.strengths=[]",
         "series.strength_pressure=2e5", "series.rate_factors=[2.0]"]


def load(extra=()):
    return config.load(series.SCHEMA, None, SHORT + list(extra), 1)


class Kill(Exception):
    pass


def killing_run_one(out_dir, start_from):
    """The series' run function, interrupted in the shearing of the second run it starts."""
    started = []

    def run(cfg, folder, progress):
        started.append(folder.name)

        def kill(r, row):
            if len(started) == 2 and row["stage"] == 1 and row["eps_a"] > 0.001:
                raise Kill

        test = triaxial.TriaxialTest(cfg, log=lambda *a: None)
        if (folder / "checkpoint.h5").is_file():
            return test.run(folder, progress=False, resume=True)
        src = start_from.get(folder.name)
        return test.run(folder, progress=False, observers=[kill], start_from=out_dir / src if src else None)
    return run


MPI_SCRIPT = """
from fdem import config
from fdem.campaigns import triaxial_series as series
sets = {sets!r}
series.run_series(config.load(series.SCHEMA, None, sets, 1), {out!r}, log=lambda *a: None)
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("series")
    out = {}
    killed = base / "killed"
    first, second, start_from = series.plan(load())
    with pytest.raises(Kill):
        series.run_series(load(), killed, log=lambda *a: None, run_one=killing_run_one(killed, start_from))
    out["partial"] = sorted(p.name for p in killed.iterdir())
    out["killed"] = (killed, series.run_series(load(), killed, log=lambda *a: None))
    return out


@pytest.fixture(scope="module")
def mpi_series(tmp_path_factory):
    """The same series on 2 ranks (its own fixture: a failure here fails only the test that uses it)."""
    base = tmp_path_factory.mktemp("series-mpi")
    script = base / "mpi.py"
    script.write_text(MPI_SCRIPT.format(sets=SHORT, out=str(base / "mpi")))
    return base / "mpi", mpirun(2, script, cwd=base)


def test_the_plan_names_the_runs_and_shares_what_is_the_same():
    cfg = config.load(series.SCHEMA, None, [f'triaxial.sample="{SAMPLE}"', "cohesive.ft_mean=10e6",
                                            "series.rate_factors=[0.5]", "series.mesh_sizes=[0.006]"], 1)
    first, second, start_from = series.plan(cfg)
    names = [j.name for j in first]
    assert names[:8] == [f"p{p:.2f}MPa-{k}" for p in (0.4, 0.8, 1.2, 1.6) for k in ("breakable", "unbreakable")]
    # 10 MPa is the base strength: that run is the pressure series' 0.8 MPa breakable run
    assert names[8:] == ["p0.80MPa-breakable-ft8MPa", "p0.80MPa-breakable-ft15MPa", "p0.80MPa-breakable-ft20MPa",
                         "p0.80MPa-breakable-ft25MPa", "p0.80MPa-breakable-h6mm"]
    assert [j.name for j in second] == ["p0.80MPa-breakable-rate0.5"]
    assert start_from == {"p0.80MPa-breakable-rate0.5": "p0.80MPa-breakable"}
    rate = second[0].cfg
    assert rate["shear"]["inertial_number"] == pytest.approx(0.5 * cfg["shear"]["inertial_number"], rel=1e-15)
    ft8 = next(j for j in first if j.name.endswith("ft8MPa")).cfg
    assert ft8["cohesive"]["ft_mean"] == 8e6 and ft8["triaxial"]["pressure"] == 0.8e6 and "series" not in ft8
    assert next(j for j in first if j.name == "p0.40MPa-unbreakable").cfg["cohesive"]["breakable"] == "none"


def test_killed_and_resumed_series_equals_the_uninterrupted_one_on_two_ranks(runs, mpi_series):
    killed, result = runs["killed"]
    assert "p0.20MPa-unbreakable" in runs["partial"] and "fits.json" not in runs["partial"]
    mpi, p = mpi_series
    assert p.returncode == 0, p.stderr[-2000:]
    assert (mpi / "series.csv").read_text() == (killed / "series.csv").read_text()
    for name in result["runs"]:
        assert (mpi / name / "history.csv").read_text() == (killed / name / "history.csv").read_text()
    a, b = json.loads((mpi / "fits.json").read_text()), json.loads((killed / "fits.json").read_text())
    assert a["fits"] == b["fits"] and a["table"] == b["table"]


def test_the_rate_study_shears_the_base_case_consolidation_twice_as_fast(runs):
    killed, result = runs["killed"]
    assert result["runs"] == ["p0.20MPa-unbreakable", "p0.30MPa-unbreakable", "p0.20MPa-breakable",
                              "p0.20MPa-breakable-rate2"]
    base, rate = (tx.read_history(killed / n / "history.csv") for n in ("p0.20MPa-breakable", "p0.20MPa-breakable-rate2"))
    n0 = int((base["stage"] == 0).sum())
    assert n0 > 3 and all(np.array_equal(base[k][:n0], rate[k][:n0]) for k in base)
    s = json.loads((killed / "p0.20MPa-breakable-rate2" / "summary.json").read_text())
    assert s["started_from"]["checkpoint"].endswith("p0.20MPa-breakable/checkpoint.after-consolidate.h5")
    assert s["strain_rate_per_s"] == pytest.approx(40.0, rel=1e-12)


def test_the_table_holds_each_runs_own_derived_quantities(runs):
    killed, result = runs["killed"]
    for row in result["table"]:
        run = ts.load_run(killed / row["name"])
        own = tx.summarize(run.history, sigma_3=run.sigma_3)
        for key in ("q_peak_Pa", "E_i_Pa", "phi_p_deg", "eps_v_end"):
            assert row[key] == own[key] or (np.isnan(row[key]) and np.isnan(own[key]))
        assert row["sigma_3_Pa"] == pytest.approx(run.sigma_3, rel=1e-9)
    unb = result["fits"]["unbreakable"]
    assert unb["sigma_3_Pa"] == [2e5, 3e5] and "K" in unb["E_i"]
    assert "note" in unb["phi_p"]  # an exponential needs 3 pressures: a note, not a crash
    assert (killed / "pressure_series.png").is_file() and (killed / "moduli_strength.png").is_file()


@pytest.mark.parametrize("setting, message", [
    ("series.pressures=[]", "both empty"),
    ("series.pressures=[-1e5]", "positive"),
    ('series.kinds="soft"', "series.kinds"),
    ("series.rate_factors=[0.5, 0.5]", "repeats"),
])
def test_bad_input_is_one_clear_error(tmp_path, capsys, setting, message):
    sets = [a for s in SHORT for a in ("--set", s)] + ["--set", setting]
    if setting == "series.pressures=[]":
        sets += ["--set", "series.strengths=[]"]
    assert cli.main(["triaxial-series", *sets, "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1
    assert not (tmp_path / "out" / "fits.json").exists()


def test_a_folder_that_is_not_a_triaxial_run_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="no summary.json"):
        ts.load_run(tmp_path)
    (tmp_path / "summary.json").write_text(json.dumps({"command": "crush"}))
    with pytest.raises(ConfigError, match="not of `fdem triaxial`"):
        ts.load_run(tmp_path)
