"""Monte Carlo crushing campaign and Weibull analysis (paper Sect. 3, Eq. 13-16; `fdem weibull`).

N single-particle crushing runs per diameter, run i with seed base + i (the same seeds at every
diameter), each in its own folder out_dir/d060.0mm/run_0007/. The runs are split statically
round-robin over the MPI ranks. A run whose folder holds summary.json is finished and is read
back instead of recomputed, so an interrupted campaign resumes where it stopped. Rank 0 then
writes strengths.csv (sigma = F/d^2, Eq. 13), weibull.json (Eq. 15-16 fit, KS test, size effect
of Eq. 14) and weibull.png (the paper's Fig. 4).

Mesh size at other diameters (mesh_scaling, `--mesh-scaling`):
- "fixed" (default): mesh.h stays the same (a material with a fixed flaw spacing), so a larger
  particle has more CIEs and the weakest-link effect that Eq. (14) describes is sampled; the
  strengths of the CIEs are drawn per run from its seed.
- "similar": h = mesh.h d / mesh.diameter, meshes equal up to scale, so that a change of strength
  with d is not a change of the mesh. With independent CIE strengths a seed then gives the same
  strengths at every size; a size effect comes from a length of the material: the correlation
  length of the strength field (cohesive.correlation_length) and the fracture energies.
"""

from __future__ import annotations

import argparse
import copy
import csv
import io
import math
import os
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from fdem import config
from fdem.analysis import weibull
from fdem.errors import ConfigError
from fdem.run.output import write_json
from fdem.campaigns import sweep
from fdem.campaigns.sweep import SingleRank  # noqa: F401  (public: a stand-in communicator)

MESH_SCALINGS = ("fixed", "similar")

CSV_COLUMNS = ["diameter_m", "run", "seed", "peak_force_N", "platen_distance_m", "sigma_Pa", "disp_at_peak_m",
               "n_broken", "n_fragments", "largest_fragment_fraction", "energy_residual", "failed", "wall_s"]
def diameter_folder(d: float) -> str:
    """Folder name of a diameter [m]: d060.0mm (mm, one decimal), stable across re-runs."""
    return f"d{d * 1e3:05.1f}mm"


def run_folder(out_dir: str | Path, d: float, i: int) -> Path:
    return Path(out_dir) / diameter_folder(d) / f"run_{i:04d}"


def _check_inputs(runs: int, diameters: list[float], mesh_scaling: str = "fixed") -> None:
    if mesh_scaling not in MESH_SCALINGS:
        raise ConfigError(f"--mesh-scaling must be one of {', '.join(MESH_SCALINGS)}, got {mesh_scaling!r}")
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 3:
        raise ConfigError(f"--runs must be an integer >= 3 (a Weibull fit needs at least 3 strengths; "
                          f"the paper uses >= 30), got {runs!r}")
    if not diameters:
        raise ConfigError("--diameters: give at least one diameter [m]")
    for d in diameters:
        if not (isinstance(d, (int, float)) and math.isfinite(d) and d > 0):
            raise ConfigError(f"--diameters must be positive, finite lengths in metres, got {d!r}")
    names = [diameter_folder(d) for d in diameters]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"--diameters: several diameters round to the same folder {', '.join(dup)} "
                          "(0.1 mm resolution)")


def mesh_size(base_cfg: dict, d: float, mesh_scaling: str) -> float:
    """mesh.h of the runs at diameter d [m]: the base h ("fixed") or scaled with d ("similar")."""
    h = float(base_cfg["mesh"]["h"])
    return h * float(d) / float(base_cfg["mesh"]["diameter"]) if mesh_scaling == "similar" else h


def _job_config(base_cfg: dict, d: float, i: int, mesh_scaling: str = "fixed") -> dict:
    cfg = copy.deepcopy(base_cfg)
    cfg["run"]["seed"] = base_cfg["run"]["seed"] + i
    cfg["mesh"]["diameter"] = float(d)
    cfg["mesh"]["h"] = mesh_size(base_cfg, d, mesh_scaling)
    return cfg


def _sigma(s: dict) -> float:
    """Eq. (13) of one run summary [Pa]."""
    return float(weibull.characteristic_stress(float(s["peak_force_N"]), float(s["platen_distance_at_peak_m"])))


def _classify(rec: dict, d: float, i: int) -> dict:
    """A sweep record as a campaign record: diameter, run, seed; ok | unbroken | error."""
    out = {"diameter_m": float(d), "run": i, "seed": rec["key"]["seed"], "status": rec["status"]}
    if rec["status"] == "error":
        out["error"] = rec["error"]
        return out
    out["status"] = "ok" if rec["summary"].get("failed", False) else "unbroken"
    out["summary"], out["resumed"] = rec["summary"], rec["resumed"]
    return out


def _log_record(log: Callable, rank: int, d: float, i: int, rec: dict) -> None:
    where = f"[rank {rank}] d = {d * 1e3:.1f} mm, run {i} (seed {rec['key']['seed']})"
    if "stale" in rec:
        log(f"{where}: summary.json has seed {rec['stale'].get('seed')}, rerunning")
    if rec["status"] == "error":
        log(f"{where}: FAILED ({rec['error']}); excluded")
        return
    s = rec["summary"]
    note = "" if s.get("failed", False) else ", unbroken (stopped at maximum travel; not a strength)"
    log(f"{where}: F = {float(s['peak_force_N']):.4e} N, sigma = {_sigma(s) / 1e6:.4g} MPa, "
        f"{float(s.get('wall_s', 0.0)):.1f} s{note}{', resumed' if rec['resumed'] else ''}")


def _csv_row(rec: dict) -> list:
    s = rec["summary"]
    fractions = [float(v) for v in s.get("fragment_volume_fractions", [])]
    vals = {"diameter_m": rec["diameter_m"], "run": rec["run"], "seed": rec["seed"],
            "peak_force_N": float(s["peak_force_N"]), "platen_distance_m": float(s["platen_distance_at_peak_m"]),
            "sigma_Pa": _sigma(s), "disp_at_peak_m": float(s["disp_at_peak_m"]), "n_broken": int(s["n_broken"]),
            "n_fragments": int(s["n_fragments"]),
            "largest_fragment_fraction": max(fractions) if fractions else math.nan,
            "energy_residual": float(s["energy_residual"]), "failed": bool(s["failed"]), "wall_s": float(s["wall_s"])}
    # repr of floats: the CSV holds the exact numbers (a resumed campaign reproduces the file)
    return [repr(v) if isinstance(v, float) else v for v in (vals[c] for c in CSV_COLUMNS)]


def _fit_diameter(d: float, sigmas: list[float]) -> dict:
    out: dict[str, Any] = {"diameter_m": d, "n": len(sigmas)}
    s = np.asarray(sigmas, dtype=float)
    out["mean_sigma_Pa"] = float(s.mean()) if len(s) else None
    out["cov_sigma"] = float(s.std(ddof=1) / s.mean()) if len(s) >= 2 else None
    try:
        f = weibull.fit(s)
    except ValueError as e:  # fewer than 3 usable strengths: a note instead of a crash
        out.update(m=None, sigma0_Pa=None, r2=None, ks_D=None, ks_p=None, **{"ks_rejected_at_0.05": None})
        out["error"] = f"no Weibull fit at d = {d * 1e3:.1f} mm: {e} (have {len(s)} strengths of broken particles)"
        return out
    out.update(m=f.m, sigma0_Pa=f.sigma0_Pa, r2=f.r2, ks_D=f.ks_D, ks_p=f.ks_p, n=f.n,
               **{"ks_rejected_at_0.05": bool(f.ks_p < 0.05)})
    return out


def _plot(path: Path, per_d: list[dict], sigmas: dict[float, list[float]], size_eff: dict | None, base: dict,
          warning: str = "") -> None:
    """Weibull plot (paper Fig. 4) and, with >= 2 diameters, ln sigma_0 vs ln d (Eq. 14);
    `warning` (excluded runs, truncated strengths) is printed across the plot in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    def plain_log(axis, mantissas=(1, 2, 3, 5)) -> None:  # 2, 3, 5, 10 ... instead of 2 x 10^0
        def label(v, _):
            mant = v / 10 ** math.floor(math.log10(v)) if v > 0 else 0
            return f"{v:g}" if round(mant, 6) in mantissas else ""
        axis.set_major_formatter(ticker.FuncFormatter(label))
        axis.set_minor_formatter(ticker.FuncFormatter(label))

    two = size_eff is not None and "slope" in size_eff
    fig, axes = plt.subplots(1, 2 if two else 1, figsize=(12 if two else 7, 5), squeeze=False)
    ax = axes[0, 0]
    for k, r in enumerate(per_d):
        s = np.sort(np.asarray(sigmas[r["diameter_m"]], dtype=float))
        if r.get("m") is None:
            continue
        color = f"C{k}"
        y = np.log(np.log(1.0 / weibull.survival_mean_rank(len(s))))
        ax.plot(s / 1e6, y, "o", color=color, ms=4)
        x = np.geomspace(s[0], s[-1], 50)
        ax.plot(x / 1e6, r["m"] * np.log(x / r["sigma0_Pa"]), "-", color=color,
                label=f"d = {r['diameter_m'] * 1e3:.1f} mm: m = {r['m']:.2f}, $\\sigma_0$ = {r['sigma0_Pa'] / 1e6:.3g} MPa, "
                      f"KS p = {r['ks_p']:.2f} (n = {r['n']})")
    ax.set_xscale("log")
    plain_log(ax.xaxis)
    allsig = np.concatenate([np.asarray(v, dtype=float) for v in sigmas.values()]) if sigmas else np.zeros(0)
    if len(allsig) and allsig.max() < 3 * allsig.min():  # a narrow range holds no 1-2-3-5 tick: plain ticks
        ax.xaxis.set_major_locator(ticker.MaxNLocator(6))
        ax.xaxis.set_minor_locator(ticker.NullLocator())
        ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_xlabel(r"characteristic stress $\sigma = F/d^2$ [MPa] (log scale)")
    ax.set_ylabel(r"$\ln\ln(1/P_s)$, $P_s$ by mean rank")
    ax.set_title("Weibull plot (Eq. 15-16)")
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="lower right")
    if warning:
        ax.text(0.02, 0.98, warning, transform=ax.transAxes, va="top", ha="left", fontsize=9, color="red", wrap=True,
                bbox={"facecolor": "white", "edgecolor": "red", "alpha": 0.9})
    if two:
        ax = axes[0, 1]
        d = np.asarray(size_eff["diameters_m"])
        s0 = np.asarray(size_eff["sigma0_Pa"])
        ax.plot(d * 1e3, s0 / 1e6, "ko", label="fitted $\\sigma_0$ per diameter")
        dd = np.geomspace(d.min(), d.max(), 50)
        c = np.exp(np.mean(np.log(s0) - size_eff["slope"] * np.log(d)))
        ax.plot(dd * 1e3, c * dd ** size_eff["slope"] / 1e6, "k-",
                label=f"least squares: slope {size_eff['slope']:.3f} (m implied {size_eff['m_implied']:.2f})")
        if base.get("m"):  # Eq. (14) with the modulus of the base diameter, through its sigma_0
            ax.plot(dd * 1e3, base["sigma0_Pa"] * (dd / base["diameter_m"]) ** (-1.0 / base["m"]) / 1e6, "r--",
                    label=f"Eq. (14): slope $-1/m$ = {-1.0 / base['m']:.3f} (m = {base['m']:.2f})")
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain_log(ax.xaxis)
        plain_log(ax.yaxis, range(1, 10))  # sigma_0 spans less than a decade
        ax.set_xlabel("particle diameter d [mm] (log scale)")
        ax.set_ylabel(r"$\sigma_0$ [MPa] (log scale)")
        ax.set_title("size effect (Eq. 14)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    os.replace(tmp, path)


def _collect(out_dir: Path, records: list[dict], diameters: list[float], base_d: float, runs: int, size: int,
             wall_s: float, mesh_h: dict[float, float], mesh_scaling: str) -> dict:
    """Rank 0: strengths.csv, weibull.png and (last) weibull.json from the job records."""
    records = sorted(records, key=lambda r: (r["diameter_m"], r["run"]))
    done = [r for r in records if r["status"] in ("ok", "unbroken")]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in done:
        w.writerow(_csv_row(r))
    sweep.atomic_text(out_dir / "strengths.csv", buf.getvalue())

    sigmas = {float(d): [_sigma(r["summary"]) for r in records if r["status"] == "ok" and r["diameter_m"] == d]
              for d in sorted(diameters)}
    per_d = [{**_fit_diameter(d, s), "mesh_h_m": mesh_h[d]} for d, s in sigmas.items()]
    # top level: the base diameter if it is one of the campaign's, else the first given
    names = [diameter_folder(d) for d in diameters]
    top_d = float(diameters[names.index(diameter_folder(base_d))] if diameter_folder(base_d) in names else diameters[0])
    base = next(r for r in per_d if r["diameter_m"] == top_d)
    result: dict[str, Any] = {k: base[k] for k in ("diameter_m", "m", "sigma0_Pa", "r2", "ks_D", "ks_p", "n")}
    if "error" in base:
        result["error"] = base["error"]
    result["per_diameter"] = per_d
    size_eff = None
    if len(diameters) >= 2:
        fitted = [r for r in per_d if r.get("m") is not None]
        if len(fitted) >= 2:
            dd = [r["diameter_m"] for r in fitted]
            s0 = [r["sigma0_Pa"] for r in fitted]
            slope, m_implied = weibull.size_effect(np.array(dd), np.array(s0))
            size_eff = {"slope": slope, "m_implied": m_implied, "diameters_m": dd, "sigma0_Pa": s0}
        else:
            size_eff = {"error": "the size effect needs Weibull fits at >= 2 diameters"}
        result["size_effect"] = size_eff
    result["runs"] = runs
    result["mesh_scaling"] = mesh_scaling
    result["failed_runs"] = [{k: r[k] for k in ("diameter_m", "run", "seed", "error")}
                             for r in records if r["status"] == "error"]
    result["unbroken_runs"] = [{"diameter_m": r["diameter_m"], "run": r["run"], "seed": r["seed"],
                                "peak_force_N": float(r["summary"]["peak_force_N"])}
                               for r in records if r["status"] == "unbroken"]
    result["strengths_truncated"] = sum(int(r["summary"].get("strengths_truncated", 0)) for r in done)
    result["runs_with_truncated_strengths"] = sum(int(r["summary"].get("strengths_truncated", 0)) > 0 for r in done)
    result["ranks"] = size
    result["wall_s"] = wall_s
    result["warning"] = campaign_warning(result)
    _plot(out_dir / "weibull.png", per_d, sigmas, size_eff, base, result["warning"])
    write_json(out_dir / "weibull.json", result)  # atomic (temp + os.replace), written last
    return result


def campaign_warning(result: dict) -> str:
    """What the fit leaves out or changes, in words ("" if nothing): excluded runs (failed, or
    unbroken at the maximum travel: the sample is censored) and strengths truncated at the
    snap-back limit (cohesive.energy_scaling = "none")."""
    parts = []
    nf, nu = len(result["failed_runs"]), len(result["unbroken_runs"])
    if nf or nu:
        parts.append(f"{nf + nu} of {result['runs'] * len(result['per_diameter'])} runs EXCLUDED from the fit "
                     f"({nf} failed, {nu} unbroken): the sample is biased")
    if result["strengths_truncated"]:
        parts.append(f"{result['strengths_truncated']} CIE strengths truncated at the snap-back limit in "
                     f"{result['runs_with_truncated_strengths']} runs")
    return "; ".join(parts)


def _print(line: str) -> None:
    print(line, flush=True)  # under mpirun stdout is a pipe: unflushed lines would arrive at the end


def run_campaign(base_cfg: dict, out_dir: str | Path, runs: int = 30, diameters: list[float] | None = None,
                 comm=None, crush: Callable | None = None, log: Callable = _print,
                 progress: bool | None = False, mesh_scaling: str = "fixed") -> dict:
    """Monte Carlo crushing campaign over `runs` seeds (base seed + i) at each diameter [m];
    returns the weibull.json dict on rank 0, {} on the other ranks. mesh_scaling: "fixed" or
    "similar" (the module's docstring). A run folder holding another seed or mesh size is rerun.

    `crush(cfg, folder, progress) -> summary` runs one test (default fdem.crushing.run_crush);
    `comm` is an mpi4py communicator (default COMM_WORLD); jobs j go to rank j % size.
    """
    t0 = time.perf_counter()
    base_d = float(base_cfg["mesh"]["diameter"])
    diameters = [float(d) for d in (diameters if diameters is not None else [base_d])]
    _check_inputs(runs, diameters, mesh_scaling)
    if crush is None:
        from fdem.experiments.crushing import run_crush as crush  # lazy: the campaign module imports without it
    comm = comm if comm is not None else sweep.default_comm()
    size = comm.Get_size()
    out = Path(out_dir)
    sweep.prepare(out, base_cfg, comm, log=log,
                  describe=f"weibull campaign: {runs} runs x {len(diameters)} diameter(s) "
                           f"({', '.join(f'{d * 1e3:.1f}' for d in diameters)} mm), seeds {base_cfg['run']['seed']}.."
                           f"{base_cfg['run']['seed'] + runs - 1}, {size} rank(s), output {out}/")
    where = {}
    jobs = []
    for d in diameters:
        for i in range(runs):
            cfg = _job_config(base_cfg, d, i, mesh_scaling)
            job = sweep.Job(f"{diameter_folder(d)}/run_{i:04d}", cfg,
                            {"seed": cfg["run"]["seed"], "mesh_h_m": cfg["mesh"]["h"]})
            where[job.name] = (d, i)
            jobs.append(job)
    records = sweep.run_jobs(jobs, out, crush, comm, progress,
                             on_record=lambda rank, job, rec: _log_record(log, rank, *where[job.name], rec))
    if comm.Get_rank() != 0:
        return {}
    records = [_classify(r, *where[r["name"]]) for r in records]
    result = _collect(out, records, diameters, base_d, runs, size,
                      time.perf_counter() - t0, {d: mesh_size(base_cfg, d, mesh_scaling) for d in diameters}, mesh_scaling)
    if result.get("m") is not None:
        log(f"Weibull fit at d = {result['diameter_m'] * 1e3:.1f} mm: m = {result['m']:.3f}, "
            f"sigma_0 = {result['sigma0_Pa'] / 1e6:.4g} MPa, KS p = {result['ks_p']:.3f} (n = {result['n']}; "
            f"excluded: {len(result['failed_runs'])} failed, {len(result['unbroken_runs'])} unbroken)")
    else:
        log(f"weibull: {result['error']}")
    if result["warning"]:
        log(f"WARNING: {result['warning']}")
    se = result.get("size_effect")
    if se and "slope" in se:
        log(f"size effect (Eq. 14): slope of ln sigma_0 vs ln d = {se['slope']:.4f}, m implied = {se['m_implied']:.3f}")
    return result


def add_parser(subparsers, common=None) -> argparse.ArgumentParser:
    """Register `fdem weibull` on an argparse subparsers object."""
    p = subparsers.add_parser("weibull", help="Monte Carlo crushing campaign and Weibull analysis (paper Sect. 3)",
                              description="Runs N single-particle crushing tests (seeds SEED..SEED+N-1) per diameter, "
                                          "resumable and MPI-parallel (mpirun -n P fdem weibull ...), and fits the "
                                          "Weibull distribution of sigma = F/d^2 (Eq. 13-16).")
    p.add_argument("config", nargs="?", help="TOML configuration file (defaults apply without one)")
    p.add_argument("--runs", type=int, default=30, help="runs per diameter, >= 3 (paper: >= 30; default 30)")
    p.add_argument("--diameters", type=float, nargs="+", default=None, metavar="D",
                   help="particle diameters [m] (default: mesh.diameter of the config)")
    p.add_argument("--mesh-scaling", choices=MESH_SCALINGS, default="fixed",
                   help="mesh.h at other diameters: 'fixed' (the same h: a fixed flaw spacing, default) or "
                        "'similar' (h scaled with d: meshes equal up to scale)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value (TOML syntax), repeatable")
    p.add_argument("--seed", type=int, default=None, help="base random seed (run.seed); run i uses seed + i")
    p.add_argument("--out", default="results/weibull", help="campaign folder (default results/weibull)")
    p.add_argument("--threads", type=int, default=None, help="OpenMP threads per run (run.threads; 0 = all cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar: each run prints a status line every 10 minutes instead (logs)")
    p.set_defaults(func=cmd_weibull, mpi=True)  # the runs split over the ranks
    return p


def cmd_weibull(args) -> int:
    """fdem weibull: load the config, run the campaign, print where the results are."""
    diameters = args.diameters
    _check_inputs(args.runs, diameters if diameters is not None else [1.0], args.mesh_scaling)  # before any work
    overrides = list(args.set) + ([f"run.threads={args.threads}"] if args.threads is not None else [])
    from fdem.experiments.crushing import CRUSH

    cfg = config.load(CRUSH, args.config, overrides, args.seed)
    result = run_campaign(cfg, args.out, runs=args.runs, diameters=diameters,
                          progress=False if args.no_progress else None, mesh_scaling=args.mesh_scaling)
    if result:  # rank 0
        print(f"output: {args.out}/ (strengths.csv, weibull.json, weibull.png, config.toml, "
              f"{diameter_folder(result['diameter_m'])}/run_NNNN/)")
    return 0
