"""Monte Carlo crushing campaign (fdem.campaign): seeds, resume, failed runs, size effect, MPI.

No real crushing runs: a fake `crush` writes a run folder the way fdem.crushing.run_crush does
(.partial files renamed, summary.json last) with a peak force drawn from a Weibull distribution
seeded by run.seed, so every result is a deterministic function of the seeds.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from fdem.campaigns import weibull_campaign as campaign
from fdem import config
from fdem.analysis import weibull
from fdem.errors import ConfigError, InstabilityError
from mpi_run import mpirun

M_TRUE, S0_TRUE, D0 = 4.0, 10e6, 0.06  # Weibull modulus, sigma_0 [Pa] at D0 [m] of the fake


def base_cfg(seed: int = 0, threads: int = 0) -> dict:
    return {"mesh": {"diameter": D0, "h": 0.01}, "run": {"seed": seed, "threads": threads}}


class FakeCrush:
    """Stand-in for run_crush. sigma = s0 * Weibull(M_TRUE) from run.seed (with the diameter mixed
    in when `independent`, so the sizes do not share their draws); F = sigma d^2, and the platen
    distance at failure is d. Seeds in `error` raise InstabilityError (leaving error.txt), in
    `unbroken` stop at maximum travel (failed = False), in `interrupt` raise KeyboardInterrupt
    mid-run (leaving a .partial file)."""

    def __init__(self, error=(), unbroken=(), interrupt=(), size_effect=False, independent=False):
        self.error, self.unbroken, self.interrupt = set(error), set(unbroken), set(interrupt)
        self.size_effect, self.independent = size_effect, independent
        self.calls: list[tuple[float, int]] = []

    def __call__(self, cfg: dict, out_dir, progress=False) -> dict:
        seed, d = cfg["run"]["seed"], cfg["mesh"]["diameter"]
        self.calls.append((d, seed))
        folder = Path(out_dir)
        folder.mkdir(parents=True, exist_ok=True)
        for stale in ("summary.json", "error.txt"):
            (folder / stale).unlink(missing_ok=True)
        with open(folder / "calls.txt", "a") as f:  # which rank ran this folder, once per call
            f.write(os.environ.get("OMPI_COMM_WORLD_RANK", "0") + "\n")
        (folder / "config.toml").write_text(config.dumps(cfg))
        partial = folder / "history.csv.partial"
        partial.write_text("time_s,force_N\n0.0,0.0\n")
        if seed in self.interrupt:
            raise KeyboardInterrupt
        if seed in self.error:
            (folder / "error.txt").write_text("InstabilityError: energy blow-up\n")
            raise InstabilityError(f"energy blow-up (seed {seed})")
        rng = np.random.default_rng([seed, round(d * 1e6)] if self.independent else seed)
        s0 = S0_TRUE * (d / D0) ** (-1.0 / M_TRUE) if self.size_effect else S0_TRUE
        sigma = s0 * rng.weibull(M_TRUE)
        os.replace(partial, folder / "history.csv")
        summary = {"peak_force_N": sigma * d**2, "platen_distance_at_peak_m": d, "disp_at_peak_m": 0.01 * d,
                   "n_broken": 40 + seed, "n_fragments": 2 + seed % 3, "fragment_volume_fractions": [0.6, 0.3, 0.1],
                   "energy_residual": 1e-3, "failed": seed not in self.unbroken, "steps": 1000,
                   "wall_s": 0.001 * (seed + 1), "seed": seed, "threads": cfg["run"]["threads"], "h": cfg["mesh"]["h"],
                   "mesh_h_m": cfg["mesh"]["h"]}
        tmp = folder / "summary.json.partial"
        tmp.write_text(json.dumps(summary))
        os.replace(tmp, folder / "summary.json")  # last, atomically
        return summary


def read_csv(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def campaign_run(out, fake, runs=30, diameters=None, cfg=None, log=None) -> dict:
    lines = [] if log is None else log
    return campaign.run_campaign(cfg or base_cfg(), out, runs=runs, diameters=diameters,
                                 comm=campaign.SingleRank(), crush=fake, log=lines.append)


PER_DIAMETER_KEYS = {"diameter_m", "mesh_h_m", "m", "sigma0_Pa", "r2", "ks_D", "ks_p", "ks_rejected_at_0.05", "n",
                     "mean_sigma_Pa", "cov_sigma"}


@pytest.mark.parametrize("seed", [0, 5])
def test_thirty_runs_single_rank(tmp_path, seed):
    out = tmp_path / "camp"
    fake = FakeCrush()
    res = campaign.run_campaign(base_cfg(seed), out, runs=30, crush=fake, log=lambda s: None)  # default comm
    rows = read_csv(out / "strengths.csv")
    assert list(rows[0]) == campaign.CSV_COLUMNS
    assert [int(r["run"]) for r in rows] == list(range(30))
    assert [int(r["seed"]) for r in rows] == list(range(seed, seed + 30))
    assert sorted(s for _, s in fake.calls) == list(range(seed, seed + 30))
    sig = np.array([float(r["sigma_Pa"]) for r in rows])
    np.testing.assert_allclose(sig, [float(r["peak_force_N"]) / D0**2 for r in rows], rtol=1e-14)  # Eq. 13
    assert all(r["failed"] == "True" and float(r["largest_fragment_fraction"]) == 0.6 for r in rows)

    data = json.loads((out / "weibull.json").read_text())
    assert data == res
    f = weibull.fit(sig)  # consistency with the module that the paper's Eq. 15-16 live in
    for key in ("m", "sigma0_Pa", "ks_D", "ks_p"):
        assert data[key] == pytest.approx(getattr(f, key), rel=1e-12)
    assert data["n"] == 30 and data["runs"] == 30 and data["ranks"] == 1
    assert data["failed_runs"] == [] and data["unbroken_runs"] == [] and "size_effect" not in data
    (per,) = data["per_diameter"]
    assert set(per) == PER_DIAMETER_KEYS
    assert per["m"] == data["m"] and per["diameter_m"] == D0
    assert per["mean_sigma_Pa"] == pytest.approx(sig.mean()) and per["cov_sigma"] == pytest.approx(sig.std(ddof=1) / sig.mean())
    assert per["ks_rejected_at_0.05"] == (f.ks_p < 0.05)
    # the fake's distribution is recovered (30 grains: m biased low, see test_weibull)
    assert 2.5 < data["m"] < 6.0 and abs(data["sigma0_Pa"] / S0_TRUE - 1) < 0.15
    assert sorted(p.name for p in (out / "d060.0mm").iterdir()) == [f"run_{i:04d}" for i in range(30)]
    assert (out / "weibull.png").stat().st_size > 10_000
    assert (out / "config.toml").read_text() == config.dumps(base_cfg(seed))
    assert not list(out.rglob("*.tmp"))


def test_resume_after_interruption_gives_the_uninterrupted_result(tmp_path):
    ref = tmp_path / "ref"
    campaign_run(ref, FakeCrush())

    out = tmp_path / "camp"
    with pytest.raises(KeyboardInterrupt):  # Ctrl-C in run 12: propagates out of the campaign
        campaign_run(out, FakeCrush(interrupt={12}))
    d = out / "d060.0mm"
    assert len(list(d.glob("run_*/summary.json"))) == 12
    assert (d / "run_0012" / "history.csv.partial").exists() and not (d / "run_0012" / "summary.json").exists()
    assert not (out / "weibull.json").exists() and not (out / "strengths.csv").exists()

    fake, log = FakeCrush(), []
    res = campaign_run(out, fake, log=log)
    assert sorted(s for _, s in fake.calls) == list(range(12, 30))  # 18 calls: runs 0..11 not recomputed
    assert sum("resumed" in line for line in log) == 12
    assert (d / "run_0012" / "calls.txt").read_text().count("\n") == 2  # the interrupted folder was rerun
    assert (d / "run_0000" / "calls.txt").read_text().count("\n") == 1
    assert (out / "strengths.csv").read_text() == (ref / "strengths.csv").read_text()
    assert len(read_csv(out / "strengths.csv")) == 30 and res["n"] == 30
    ref_json = json.loads((ref / "weibull.json").read_text())
    assert {k: res[k] for k in ("m", "sigma0_Pa", "ks_p")} == {k: ref_json[k] for k in ("m", "sigma0_Pa", "ks_p")}

    # a finished campaign is all read back; more runs add only the new seeds; threads may change
    fake = FakeCrush()
    campaign_run(out, fake, runs=35, cfg=base_cfg(threads=1))
    assert sorted(s for _, s in fake.calls) == list(range(30, 35))
    assert len(read_csv(out / "strengths.csv")) == 35


def test_resume_with_other_settings_is_refused(tmp_path):
    out = tmp_path / "camp"
    campaign_run(out, FakeCrush(), runs=5)
    fake = FakeCrush()
    with pytest.raises(ConfigError, match=r"other settings \(run\.seed\)"):
        campaign_run(out, fake, runs=5, cfg=base_cfg(seed=5))  # would count seed-7 runs as seed 5+7
    cfg = base_cfg()
    cfg["mesh"]["h"] = 0.005
    with pytest.raises(ConfigError, match=r"mesh\.h"):
        campaign_run(out, fake, runs=5, cfg=cfg)
    assert fake.calls == []


def test_failed_and_unbroken_runs_are_listed_and_excluded(tmp_path):
    out = tmp_path / "camp"
    log = []
    res = campaign_run(out, FakeCrush(error={3}, unbroken={5}), log=log)
    assert res["failed_runs"] == [{"diameter_m": D0, "run": 3, "seed": 3, "error": "InstabilityError: energy blow-up (seed 3)"}]
    assert [(r["run"], r["seed"]) for r in res["unbroken_runs"]] == [(5, 5)]
    run_lines = [line for line in log if line.startswith("[rank 0] d = 60.0 mm, run ")]
    assert len(run_lines) == 30
    assert sum("FAILED" in line for line in run_lines) == 1 and sum("unbroken" in line for line in run_lines) == 1
    assert "excluded: 1 failed, 1 unbroken" in log[-2]
    # said loudly: in the fit (weibull.json) and on the figure, and as the log's last line
    assert res["warning"].startswith("2 of 30 runs EXCLUDED from the fit (1 failed, 1 unbroken)")
    assert log[-1] == "WARNING: " + res["warning"]
    assert json.loads((out / "weibull.json").read_text())["warning"] == res["warning"]
    assert (out / "d060.0mm" / "run_0003" / "error.txt").exists()
    rows = read_csv(out / "strengths.csv")
    assert [int(r["run"]) for r in rows] == [i for i in range(30) if i != 3]  # finished runs, unbroken included
    assert [r["run"] for r in rows if r["failed"] == "False"] == ["5"]
    broken = [float(r["sigma_Pa"]) for r in rows if r["failed"] == "True"]
    assert res["n"] == 28 == len(broken)
    assert res["m"] == pytest.approx(weibull.fit(broken).m, rel=1e-12)
    # on resume the failed folder (no summary.json) is rerun, nothing else
    fake = FakeCrush(error={3}, unbroken={5})
    res2 = campaign_run(out, fake)
    assert fake.calls == [(D0, 3)] and res2["m"] == res["m"] and res2["failed_runs"] == res["failed_runs"]


def test_too_few_strengths_give_an_error_note_not_a_crash(tmp_path):
    out = tmp_path / "camp"
    res = campaign_run(out, FakeCrush(error={1}), runs=3, log=[])
    assert res["m"] is None and "at least 3" in res["error"] and res["n"] == 2
    assert "error" in res["per_diameter"][0]
    assert json.loads((out / "weibull.json").read_text())["error"] == res["error"]
    assert len(read_csv(out / "strengths.csv")) == 2 and (out / "weibull.png").exists()


def test_size_effect_recovers_the_slope_of_eq_14(tmp_path):
    out = tmp_path / "camp"
    diameters = [0.18, 0.02, 0.06]
    fake = FakeCrush(size_effect=True, independent=True)
    runs = 100  # 100 per size: the slope's scatter is about 0.019 (300 synthetic campaigns)
    res = campaign_run(out, fake, runs=runs, diameters=diameters)
    se = res["size_effect"]
    assert se["diameters_m"] == [0.02, 0.06, 0.18]
    assert abs(se["slope"] + 1 / M_TRUE) < 0.06  # no size effect (slope 0) would fail by 0.25
    assert se["m_implied"] == pytest.approx(-1 / se["slope"])
    assert se["sigma0_Pa"][0] > se["sigma0_Pa"][1] > se["sigma0_Pa"][2]  # smaller is stronger
    assert res["diameter_m"] == D0 and res["m"] == res["per_diameter"][1]["m"]  # top level: the base diameter
    assert sorted(p.name for p in out.glob("d*mm")) == ["d020.0mm", "d060.0mm", "d180.0mm"]
    rows = read_csv(out / "strengths.csv")
    assert len(rows) == 3 * runs and [float(r["diameter_m"]) for r in rows[::runs]] == [0.02, 0.06, 0.18]
    for d in diameters:  # same seeds and mesh.h at every size
        s = [json.loads(p.read_text()) for p in sorted((out / campaign.diameter_folder(d)).glob("run_*/summary.json"))]
        assert [x["seed"] for x in s] == list(range(runs))
        assert all(x["h"] == pytest.approx(0.01, rel=1e-12) for x in s)
    assert (out / "weibull.png").stat().st_size > 10_000


def test_similar_meshes_scale_h_with_d_and_a_changed_mesh_size_is_rerun(tmp_path):
    out = tmp_path / "camp"
    fake = FakeCrush()
    campaign_run(out, fake, runs=5, diameters=[0.03, 0.06])  # fixed: h = 0.01 at both sizes
    assert sorted(set(fake.calls)) == [(d, s) for d in (0.03, 0.06) for s in range(5)]
    fake.calls.clear()
    lines = []
    res = campaign.run_campaign(base_cfg(), out, runs=5, diameters=[0.03, 0.06], comm=campaign.SingleRank(),
                                crush=fake, log=lines.append, mesh_scaling="similar")
    # at the base diameter the mesh is the same (read back); at 30 mm h halves: every run again
    assert fake.calls == [(0.03, s) for s in range(5)]
    assert sum("rerunning" in line for line in lines) == 5
    assert res["mesh_scaling"] == "similar"
    assert [r["mesh_h_m"] for r in res["per_diameter"]] == pytest.approx([0.005, 0.01], rel=1e-12)
    for d, h in ((0.03, 0.005), (0.06, 0.01)):
        s = [json.loads(p.read_text()) for p in sorted((out / campaign.diameter_folder(d)).glob("run_*/summary.json"))]
        assert [x["h"] for x in s] == pytest.approx([h] * 5, rel=1e-12)
    with pytest.raises(ConfigError, match="--mesh-scaling must be one of fixed, similar"):
        campaign.run_campaign(base_cfg(), out, runs=5, crush=fake, mesh_scaling="scaled")


MPI_SCRIPT = """
import json, sys
sys.path[:0] = [{tests!r}, {root!r}]  # this test module, and the tests' shared modules
from mpi4py import MPI
from fdem.campaigns import weibull_campaign as campaign
from test_weibull_campaign import FakeCrush, base_cfg
res = campaign.run_campaign(base_cfg(), {out!r}, runs=10, crush=FakeCrush())
assert (res != {{}}) == (MPI.COMM_WORLD.Get_rank() == 0)
"""


def run_mpi_campaign(tmp_path, fake="FakeCrush()"):
    """MPI_SCRIPT with the given fake under mpirun -n 2; (output folder, completed process)."""
    out = tmp_path / "mpi"
    script = tmp_path / "campaign_mpi.py"
    script.write_text(MPI_SCRIPT.format(tests=str(Path(__file__).parent), root=str(Path(__file__).parents[1]), out=str(out)).replace("FakeCrush()", fake))
    return out, mpirun(2, script, cwd=tmp_path)


def test_mpi_two_ranks_match_the_single_process_result(tmp_path):
    out, p = run_mpi_campaign(tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    folders = sorted((out / "d060.0mm").iterdir())
    assert [f.name for f in folders] == [f"run_{i:04d}" for i in range(10)]
    # every job exactly once, on rank i % 2, with one thread per rank (run.threads was 0)
    assert [f.joinpath("calls.txt").read_text() for f in folders] == [f"{i % 2}\n" for i in range(10)]
    assert all(json.loads(f.joinpath("summary.json").read_text())["threads"] == 1 for f in folders)
    ref = tmp_path / "serial"
    campaign_run(ref, FakeCrush(), runs=10)
    assert (out / "strengths.csv").read_text() == (ref / "strengths.csv").read_text()
    data = json.loads((out / "weibull.json").read_text())
    assert data["ranks"] == 2 and data["n"] == 10
    assert data["m"] == json.loads((ref / "weibull.json").read_text())["m"]


def test_mpi_interruption_on_one_rank_ends_the_job_instead_of_hanging(tmp_path):
    out, p = run_mpi_campaign(tmp_path, "FakeCrush(interrupt={3})")  # job 3 is rank 1's
    assert p.returncode != 0 and "[rank 1] campaign aborted: KeyboardInterrupt" in p.stdout + p.stderr
    assert not (out / "weibull.json").exists()


def weibull_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fdem")
    campaign.add_parser(parser.add_subparsers(dest="command", required=True))
    return parser


def test_parser_defaults_and_bad_input():
    args = weibull_parser().parse_args(["weibull"])
    assert (args.runs, args.diameters, args.out, args.seed, args.threads, args.set, args.config, args.no_progress) == \
        (30, None, "results/weibull", None, None, [], None, False)
    assert args.func is campaign.cmd_weibull
    args = weibull_parser().parse_args(["weibull", "run.toml", "--diameters", "0.03", "0.06", "--set", "a.b=1",
                                        "--set", "c.d=2", "--seed", "4", "--threads", "1", "--no-progress"])
    assert args.diameters == [0.03, 0.06] and args.set == ["a.b=1", "c.d=2"] and args.config == "run.toml"
    for argv, message in [(["--runs", "2"], "--runs must be an integer >= 3"),
                          (["--diameters", "0.06", "-0.01"], "--diameters must be positive"),
                          (["--diameters", "0.06", "0"], "--diameters must be positive"),
                          (["--diameters", "0.06", "0.06001"], "same folder d060.0mm")]:
        args = weibull_parser().parse_args(["weibull", *argv])
        with pytest.raises(ConfigError, match=message):  # before any config is loaded or run started
            args.func(args)
    with pytest.raises(ConfigError, match="--runs"):
        campaign.run_campaign(base_cfg(), "unused", runs=2, crush=FakeCrush())


def test_cmd_weibull_end_to_end_with_the_fake(tmp_path, monkeypatch, capsys):
    import types

    from fdem.experiments.crushing import CRUSH

    fake = FakeCrush()
    monkeypatch.setitem(sys.modules, "fdem.experiments.crushing", types.SimpleNamespace(run_crush=fake, CRUSH=CRUSH))
    out = tmp_path / "cli"
    args = weibull_parser().parse_args(["weibull", "--runs", "4", "--diameters", "0.03", "0.06", "--seed", "3",
                                        "--threads", "1", "--set", "mesh.h=0.02", "--out", str(out), "--no-progress"])
    assert args.func(args) == 0
    assert sorted(fake.calls) == sorted((d, s) for d in (0.03, 0.06) for s in range(3, 7))
    s = json.loads((out / "d030.0mm" / "run_0002" / "summary.json").read_text())
    assert s["seed"] == 5 and s["threads"] == 1 and s["h"] == pytest.approx(0.02)  # mesh.h is the same at every diameter
    stdout = capsys.readouterr().out
    assert "Weibull fit at d = 60.0 mm" in stdout and "size effect" in stdout and f"output: {out}/" in stdout
    assert "seed = 3" in (out / "config.toml").read_text()
