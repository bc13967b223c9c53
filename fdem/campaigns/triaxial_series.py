"""`fdem triaxial-series`: the paper's triaxial study from one sample (Sect. 5; docs/triaxial-study.md).

    fdem triaxial-series demos/triaxial_demo.toml --sample demos/sample-demo --out results/series
    mpirun -n 2 fdem triaxial-series ... (the runs split over the ranks)

Runs, each a `fdem triaxial` run in its own folder of the series folder:
- the pressure series: every `series.pressures` for each of `series.kinds` (breakable with the
  base config's CIE strength, unbreakable from the same packing): p0.80MPa-breakable, ...;
- the crushability series: breakable at `series.strength_pressure` with each mean CIE tensile
  strength of `series.strengths` (cohesive.ft_mean): p0.80MPa-breakable-ft10MPa, ...; a
  strength equal to the base config's at a pressure of the pressure series is that run;
- studies on the base case (breakable, strength_pressure, the base strength): each factor of
  `series.rate_factors` scales its shearing rate and shears the base case's consolidated sample
  (`fdem triaxial --start-from`: one consolidation shared), each size of `series.mesh_sizes`
  meshes the sample anew (specimen.h; its own consolidation).

Resumable: a run whose folder holds its summary is read back, an interrupted run continues from
its checkpoint, a changed base config is refused. The runs that consolidate are split
round-robin over the MPI ranks; the rate studies follow once the base case has consolidated.
Rank 0 then writes series.csv (one row per run: fdem.analysis.triaxial_series.table), fits.json
(power laws and exponentials against sigma_3, M; written last) and the figures of
fdem.campaigns.triaxial_series_figures.
"""

from __future__ import annotations

import argparse
import copy
import csv
import io
import math
import time
from pathlib import Path
from typing import Callable

from fdem import config
from fdem.analysis import triaxial_series as ts
from fdem.config.params import Param, Section, one_of, positive
from fdem.errors import ConfigError
from fdem.campaigns import sweep
from fdem.experiments import triaxial
from fdem.run.output import write_json


def _check_series(s: dict, cfg: dict) -> None:
    for key in ("pressures", "strengths", "rate_factors", "mesh_sizes"):
        vals = s[key]
        if not isinstance(vals, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            raise ConfigError(f"series.{key} must be a list of numbers, got {vals!r}")
        bad = [v for v in vals if not (math.isfinite(v) and v > 0)]
        if bad:
            raise ConfigError(f"series.{key} must hold positive values, got {bad}")
        if len(set(vals)) != len(vals):
            raise ConfigError(f"series.{key} repeats a value: {vals}")
    if not s["pressures"] and not s["strengths"]:
        raise ConfigError("series.pressures and series.strengths are both empty: no run to make")


SERIES = Section({
    "pressures": Param([0.4e6, 0.8e6, 1.2e6, 1.6e6], "Pa", "confining pressures of the pressure series",
                       any_length=True,
                       source="paper Sect. 5.2 (Figs. 12-13, 15-17)"),
    "kinds": Param("both", doc='assemblies of the pressure series: "both" (breakable and unbreakable, the same packing), '
                           '"breakable" or "unbreakable"', check=one_of("both", "breakable", "unbreakable"),
                   source="paper Sect. 5.1-5.2"),
    "strengths": Param([8e6, 10e6, 15e6, 20e6, 25e6], "Pa", "mean CIE tensile strengths of the crushability series",
                       any_length=True,
                       source="paper Sect. 5.3 (Fig. 18)"),
    "strength_pressure": Param(0.8e6, "Pa", "confining pressure of the crushability series and of the studies", positive,
                               "paper Sect. 5.3"),
    "rate_factors": Param([], "-", "shearing-rate factors of the rate study on the base case (e.g. [0.5])",
                          source="ours", any_length=True),
    "mesh_sizes": Param([], "m", "element sizes of the mesh study on the base case (specimen.h)",
                        source="ours", any_length=True),
}, doc="The runs of `fdem triaxial-series` (fdem.campaigns.triaxial_series).", validate=_check_series)

SCHEMA = triaxial.SCHEMA.replace(series=SERIES)
SCHEMAS = {"triaxial-series": SCHEMA}

CSV_KEYS = ["name", "kind", "sigma_3_Pa", "ft_mean_Pa", "q_peak_Pa", "eps_a_peak", "E_i_Pa", "E_50_Pa", "phi_p_deg",
            "psi_max_deg", "D_max", "eps_v_end", "eps_v_max", "M", "broken_fraction_end", "B_r", "B_r_resolution", "B_einav", "band_breakage_concentration"]


def _mpa(v: float) -> str:
    return f"{v / 1e6:.2f}MPa"


def _with(base: dict, pressure: float, breakable: bool, ft: float | None = None) -> dict:
    cfg = copy.deepcopy(base)
    cfg.pop("series", None)
    cfg["triaxial"]["pressure"] = float(pressure)
    if not breakable:
        cfg["cohesive"]["breakable"] = "none"
    if ft is not None:
        cfg["cohesive"]["ft_mean"] = float(ft)
    return cfg


def plan(base_cfg: dict) -> tuple[list[sweep.Job], list[sweep.Job], dict]:
    """(jobs that consolidate, jobs that start from another's consolidation, folder -> the folder
    whose consolidated sample it shears)."""
    s = base_cfg["series"]
    base_ft = base_cfg["cohesive"]["ft_mean"]
    first, names = [], set()

    def add(name, cfg, key):
        if name not in names:
            names.add(name)
            first.append(sweep.Job(name, cfg, key))

    for p in s["pressures"]:
        for kind in (("breakable", "unbreakable") if s["kinds"] == "both" else (s["kinds"],)):
            brk = kind == "breakable"
            add(f"p{_mpa(p)}-{kind}", _with(base_cfg, p, brk), {"pressure_Pa": float(p), "breakable": brk})
    p0 = s["strength_pressure"]
    base_name = f"p{_mpa(p0)}-breakable"
    for ft in s["strengths"]:
        name = base_name if ft == base_ft else f"{base_name}-ft{ft / 1e6:g}MPa"
        add(name, _with(base_cfg, p0, True, ft), {"pressure_Pa": float(p0), "breakable": True, "ft_mean_Pa": float(ft)})
    needs_base = bool(s["rate_factors"])
    if needs_base or s["mesh_sizes"]:
        add(base_name, _with(base_cfg, p0, True), {"pressure_Pa": float(p0), "breakable": True})
    for h in s["mesh_sizes"]:
        cfg = _with(base_cfg, p0, True)
        cfg["specimen"]["h"] = float(h)
        add(f"{base_name}-h{h * 1e3:g}mm", cfg, {"pressure_Pa": float(p0), "breakable": True, "h_m": float(h)})
    second, start_from = [], {}
    for f in s["rate_factors"]:
        cfg = _with(base_cfg, p0, True)
        sh = cfg["shear"]
        if sh["strain_rate"] > 0:
            sh["strain_rate"] = sh["strain_rate"] * f
        else:
            sh["inertial_number"] = sh["inertial_number"] * f
        name = f"{base_name}-rate{f:g}"
        second.append(sweep.Job(name, cfg, {"pressure_Pa": float(p0), "breakable": True, "rate_factor": float(f)}))
        start_from[name] = base_name
    return first, second, start_from


def run_one_triaxial(out_dir: Path, start_from: dict) -> Callable:
    """The sweep's run function: a triaxial run in its folder, resumed from its checkpoint if it
    has one, a rate study started from its base case's consolidated sample."""
    def run(cfg: dict, folder: Path, progress) -> dict:
        test = triaxial.TriaxialTest(cfg, log=lambda *a: None)
        if (folder / "checkpoint.h5").is_file():
            return test.run(folder, progress=progress, resume=True)
        src = start_from.get(folder.name)
        return test.run(folder, progress=progress, start_from=out_dir / src if src else None)
    return run


def _print(line: str) -> None:
    print(line, flush=True)


def run_series(base_cfg: dict, out_dir, comm=None, log: Callable = _print, progress: bool | None = False,
               run_one: Callable | None = None) -> dict:
    """Runs the series (module docstring); returns fits.json's dict on rank 0, {} on the others."""
    t0 = time.perf_counter()
    comm = comm if comm is not None else sweep.default_comm()
    out = Path(out_dir)
    first, second, start_from = plan(base_cfg)
    sweep.prepare(out, base_cfg, comm, log=log,
                  describe=f"triaxial series: {len(first) + len(second)} runs ({', '.join(j.name for j in first + second)}), "
                           f"{comm.Get_size()} rank(s), output {out}/")
    run_one = run_one or run_one_triaxial(out, start_from)

    def note(rank, job, rec):
        if rec["status"] == "error":
            log(f"[rank {rank}] {job.name}: FAILED ({rec['error']})")
        else:
            s = rec["summary"]
            log(f"[rank {rank}] {job.name}: q_peak {s.get('q_peak_Pa', math.nan) / 1e6:.3f} MPa at eps_a "
                f"{100 * s.get('eps_a_peak', math.nan):.2f} %, {s.get('wall_s', 0.0):.0f} s{', read back' if rec['resumed'] else ''}")

    records = sweep.run_jobs(first, out, run_one, comm, progress, on_record=note)
    if second:
        records += sweep.run_jobs(second, out, run_one, comm, progress, on_record=note)
    if comm.Get_rank() != 0:
        return {}
    return collect(out, records, base_cfg, time.perf_counter() - t0, comm.Get_size())


def collect(out: Path, records: list[dict], base_cfg: dict, wall_s: float, ranks: int) -> dict:
    """Rank 0: series.csv, the figures and (last) fits.json from the finished runs."""
    from fdem.campaigns import triaxial_series_figures as figs

    ok = [r for r in records if r["status"] == "ok"]
    runs = [ts.load_run(out / r["name"]) for r in ok]
    h = base_cfg["specimen"]["h"] if not base_cfg["specimen"]["h_relative"] else None
    result: dict = {"runs": [r["name"] for r in ok], "ranks": ranks, "wall_s": wall_s,
                    "failed_runs": [{"name": r["name"], "error": r["error"]} for r in records if r["status"] == "error"],
                    "run_wall_s": {r["name"]: r["summary"].get("wall_s") for r in ok}}
    if runs:
        rows = ts.table(runs, h=h)
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(CSV_KEYS)
        for row in rows:
            w.writerow([repr(row.get(k, math.nan)) if isinstance(row.get(k, math.nan), float) else row.get(k, "")
                        for k in CSV_KEYS])
        sweep.atomic_text(out / "series.csv", buf.getvalue())
        result["table"] = rows
        result["fits"] = ts.pressure_fits(runs)
        result["figures"] = figs.write_all(out, runs, base_cfg)
    write_json(out / "fits.json", result)
    return result


def add_parser(subparsers, common=None) -> argparse.ArgumentParser:
    p = subparsers.add_parser("triaxial-series", help="the paper's triaxial study: pressure and crushability series "
                                                      "(Sect. 5, Figs. 11-13, 15-19); resumable, MPI-parallel")
    p.add_argument("config", nargs="?", help="TOML configuration file (the triaxial test's sections and [series])")
    p.add_argument("--sample", default=None, help="the sample folder (triaxial.sample), written by `fdem sample`")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value (TOML syntax), repeatable")
    p.add_argument("--seed", type=int, default=None, help="random seed (run.seed)")
    p.add_argument("--out", default="results/triaxial-series", help="series folder (default results/triaxial-series)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar: each run prints a status line every 10 minutes instead (logs)")
    p.set_defaults(func=cmd_series, mpi=True)  # the runs split over the ranks
    return p


def cmd_series(args) -> int:
    sets = list(args.set) + ([f"triaxial.sample={str(args.sample)!r}".replace("'", '"')] if args.sample else [])
    cfg = config.load(SCHEMA, args.config, sets, args.seed)
    result = run_series(cfg, args.out, progress=False if args.no_progress else None)
    if result:
        print(f"output: {args.out}/ (series.csv, fits.json, figures, one folder per run)")
    return 0
