"""A triaxial study over a set of runs (paper Sect. 5, Figs. 11-13 and 15-19): one table row per
run, the fits against the confining stress, the net compaction from breakage, and the size
distributions before and after. Works on any set of `fdem triaxial` folders, or on runs built by
hand (tests, other codes' histories).

    runs = [load_run(folder) for folder in folders]
    rows = table(runs, h=0.008)                         # one dict per run
    fits = pressure_fits(runs)                          # {"breakable": {...}, "unbreakable": {...}}
    x, y = net_compaction(breakable_run, unbreakable_run)

Conventions as fdem.analysis.triaxial: compression positive, SI units, angles in degrees where
the key says so. The smoothing of the derived quantities is that module's (DEFAULT_SMOOTHING:
a local quadratic fit over a window of eps_a, docs/triaxial-study.md).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fdem.analysis import breakage
from fdem.analysis import triaxial as tx
from fdem.errors import ConfigError


@dataclass
class SeriesRun:
    """One triaxial run of a study.

    name       a label (the folder name for loaded runs)
    breakable  CIEs in the grains or not
    sigma_3    confining stress [Pa]
    ft_mean    mean CIE tensile strength [Pa] (nan when unbreakable)
    history    the shearing rows as column arrays (eps_a, eps_v, q_Pa, p_Pa, broken_fraction, ...)
    summary    the run's summary.json (may be empty for runs built by hand)
    """
    name: str
    breakable: bool
    sigma_3: float
    ft_mean: float
    history: dict
    summary: dict = field(default_factory=dict)

    @property
    def kind(self) -> str:
        return "breakable" if self.breakable else "unbreakable"


def load_run(folder) -> SeriesRun:
    """A finished `fdem triaxial` folder (summary.json and history.csv) as a SeriesRun."""
    folder = Path(folder)
    path = folder / "summary.json"
    if not path.is_file():
        raise ConfigError(f"{folder}: no summary.json (not a finished fdem triaxial run)")
    summary = json.loads(path.read_text())
    if summary.get("command") != "triaxial":
        raise ConfigError(f"{folder}: summary.json is of `fdem {summary.get('command')}`, not of `fdem triaxial`")
    h = tx.read_history(folder / "history.csv")
    shear = h["stage"] == 1
    if shear.sum() < 5:
        raise ConfigError(f"{folder}: fewer than 5 shearing rows")
    cfg = {}
    cfg_path = folder / "config.toml"
    if cfg_path.is_file():
        import tomllib

        cfg = tomllib.loads(cfg_path.read_text())
    ft = float(cfg.get("cohesive", {}).get("ft_mean", math.nan)) if summary.get("breakable") else math.nan
    return SeriesRun(folder.name, bool(summary["breakable"]), float(summary["pressure_Pa"]), ft,
                     {k: v[shear] for k, v in h.items()}, summary)


def _shear_summary(run: SeriesRun) -> dict:
    """fdem.analysis.triaxial.summarize of the run's shearing; {"note": why} when it is too short
    for the smoothed quantities."""
    try:
        return tx.summarize(run.history, sigma_3=run.sigma_3)
    except ConfigError as e:
        return {"note": f"{run.name}: not analysed: {e}"}


def breakage_indices(run: SeriesRun, h: float | None) -> dict:
    """Hardin's B_r (with B_r_max and B_r_resolution for the smallest fragment a mesh of size h
    can make) and Einav's B from the grain and fragment volumes of the run's summary; {} without
    them or without breakage."""
    s = run.summary
    if not run.breakable or "fragment_volumes_m3" not in s or "particle_volumes_m3" not in s:
        return {}
    before = breakage.gradation_from_volumes(np.asarray(s["particle_volumes_m3"], dtype=float))
    after = breakage.gradation_from_volumes(np.asarray(s["fragment_volumes_m3"], dtype=float))
    d_res = breakage.single_tet_diameter(h) if h else None
    hb = breakage.hardin_breakage(before, after, d_resolution=d_res)
    out = {"B_r": hb.B_r, "B_r_max": getattr(hb, "B_r_max", math.nan), "B_r_resolution": getattr(hb, "B_r_resolution", math.nan),
           "n_fragments": len(s["fragment_volumes_m3"]), "n_grains": len(s["particle_volumes_m3"])}
    if d_res is not None:
        out["B_einav"] = breakage.einav_breakage(before, after, d_min=d_res).B
    return out


TABLE_KEYS = ("sigma_3_Pa", "q_peak_Pa", "eps_a_peak", "E_i_Pa", "E_50_Pa", "phi_p_deg", "psi_max_deg", "D_max",
              "eps_v_end", "eps_v_max", "M", "broken_fraction_end")


def table(runs: list[SeriesRun], h: float | None = None) -> list[dict]:
    """One row per run: its name, kind, sigma_3, ft_mean, the derived quantities of its shearing
    (TABLE_KEYS, fdem.analysis.triaxial.summarize) and the breakage indices."""
    _check_runs(runs)
    rows = []
    for r in runs:
        s = _shear_summary(r)
        row = {"name": r.name, "kind": r.kind, "ft_mean_Pa": r.ft_mean}
        row.update({k: float(s.get(k, math.nan)) for k in TABLE_KEYS})
        if "note" in s:
            row["note"] = s["note"]
        row.update(breakage_indices(r, h))
        band = r.summary.get("shear_band") or {}
        row["band_breakage_concentration"] = float(band.get("concentration", math.nan))  # fdem.analysis.shear_band
        rows.append(row)
    return rows


def _check_runs(runs) -> None:
    if not runs:
        raise ConfigError("a triaxial study needs at least one run")
    for r in runs:
        if not (math.isfinite(r.sigma_3) and r.sigma_3 > 0):
            raise ConfigError(f"run {r.name}: the confining stress must be positive, got {r.sigma_3}")


def pressure_fits(runs: list[SeriesRun]) -> dict:
    """Per kind, over the runs of one crushability (the most common ft_mean of the kind): E_i and
    E_50 against sigma_3, E = K p_a (sigma_3/p_a)^n (Fig. 16; >= 2 pressures), phi_p and psi_max
    against sigma_3, y = y_inf + delta exp(-sigma_3/sigma_ref) (Fig. 17; >= 3 pressures), and the
    stress-dilatancy line over the pooled points of all its runs (Fig. 11). A fit that cannot be
    made is a note, not an error."""
    _check_runs(runs)
    out = {}
    for kind in ("breakable", "unbreakable"):
        mine = pressure_runs(runs, kind)
        if not mine:
            continue
        rows = [dict(_shear_summary(r), sigma_3=r.sigma_3) for r in mine]
        s3 = np.array([r["sigma_3"] for r in rows])
        res: dict = {"sigma_3_Pa": s3.tolist(), "runs": [r.name for r in mine]}
        for key, name in (("E_i_Pa", "E_i"), ("E_50_Pa", "E_50")):
            try:
                f = tx.fit_power_law(s3, [r[key] for r in rows])
                res[name] = {"K": f.K, "n": f.n, "r2": f.r2}
            except ConfigError as e:
                res[name] = {"note": str(e)}
        for key, name in (("phi_p_deg", "phi_p"), ("psi_max_deg", "psi_max")):
            try:
                f = tx.fit_exponential(s3, [r[key] for r in rows])
                res[name] = {"y_inf_deg": f.y_inf, "delta_deg": f.delta, "sigma_ref_Pa": f.sigma_ref_Pa, "r2": f.r2,
                             "at_bound": f.at_bound}
            except ConfigError as e:
                res[name] = {"note": str(e)}
        res["stress_dilatancy"] = pooled_stress_dilatancy(mine)
        out[kind] = res
    return out


def pressure_runs(runs: list[SeriesRun], kind: str) -> list[SeriesRun]:
    """The runs of one kind that form its pressure series: one crushability (the most common
    ft_mean), one run per pressure (the first), by sigma_3."""
    mine = [r for r in runs if r.kind == kind]
    if kind == "breakable" and mine:  # one crushability: the most common strength
        strengths = [r.ft_mean for r in mine]
        common = max(set(strengths), key=strengths.count)
        mine = [r for r in mine if r.ft_mean == common]
    by_p = {}
    for r in mine:  # one run per pressure: the first (studies on the base case come later in a series)
        by_p.setdefault(r.sigma_3, r)
    return sorted(by_p.values(), key=lambda r: r.sigma_3)


def pooled_stress_dilatancy(runs: list[SeriesRun]) -> dict:
    """The line q/p = M + k d over the points of every run in its own fit range (see
    fdem.analysis.triaxial.stress_dilatancy), and each run's own M."""
    d_all, eta_all, per_run = [], [], {}
    for r in runs:
        h = r.history
        try:
            sd = tx.stress_dilatancy(h["eps_a"], h["q_Pa"], h["p_Pa"], h["eps_v"])
        except ConfigError as e:
            per_run[r.name] = {"note": str(e)}
            continue
        lo, hi = sd.fit_range
        m = (sd.eps_a >= lo) & (sd.eps_a <= hi) & np.isfinite(sd.dilatancy) & np.isfinite(sd.eta)
        d_all.append(sd.dilatancy[m])
        eta_all.append(sd.eta[m])
        per_run[r.name] = {"M": sd.M, "k": sd.k, "r2": sd.r2}
    out: dict = {"per_run": per_run}
    if d_all and sum(len(d) for d in d_all) >= 3:
        try:
            f = tx.fit_stress_dilatancy(np.concatenate(d_all), np.concatenate(eta_all))
            out.update(M=f.intercept, k=f.slope, r2=f.r2, n_points=f.n_points)
        except ConfigError as e:
            out["note"] = str(e)
    return out


def net_compaction(breakable: SeriesRun, unbreakable: SeriesRun, step: float = 2e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(eps_a grid, broken fraction of the breakable run, eps_v breakable - eps_v unbreakable) on a
    common grid of axial strain: the volumetric compaction due to breakage (Fig. 19), both runs at
    the same sigma_3."""
    if not breakable.breakable or unbreakable.breakable:
        raise ConfigError("net_compaction takes a breakable and an unbreakable run")
    if not math.isclose(breakable.sigma_3, unbreakable.sigma_3, rel_tol=1e-9):
        raise ConfigError(f"net_compaction: the runs have other confining stresses ({breakable.sigma_3:g}, "
                          f"{unbreakable.sigma_3:g} Pa)")
    hb, hu = breakable.history, unbreakable.history
    top = min(hb["eps_a"].max(), hu["eps_a"].max())
    grid = np.arange(0.0, top + 1e-12, step)
    ev = np.interp(grid, hb["eps_a"], hb["eps_v"]) - np.interp(grid, hu["eps_a"], hu["eps_v"])
    bf = np.interp(grid, hb["eps_a"], hb["broken_fraction"]) if "broken_fraction" in hb else np.zeros_like(grid)
    return grid, bf, ev
