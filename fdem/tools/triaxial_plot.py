"""`fdem triaxial-plot RUN`: a triaxial run so far, while it runs or after it was killed.

A triaxial test of the demo sample takes hours (docs/triaxial.md); this draws the figures that
need only its history -- q and eps_v against eps_a (paper Fig. 10), the CIEs broken per 0.4 % of
eps_a (Fig. 14, breakable runs), the incremental and accumulated energies (Figs. 20-21) -- with
the run's own plotting functions (fdem.experiments.triaxial_figures), from RUN/history.csv (a
finished run) or RUN/history.csv.partial (one still running: rows are appended there), into
RUN/so-far/, and analyses the shearing so far (fdem.analysis.triaxial.summarize). The figures of
the deformed sample (Figs. 7-9) need the model and come with the run's end. Reads files only:
it may run beside the run, which it does not disturb.
"""

from __future__ import annotations

import csv
import math
import tomllib
from pathlib import Path

from fdem.errors import ConfigError

# the columns the figures and the analysis read
NEEDED = ("steps", "stage", "eps_a", "eps_v", "q_Pa", "W_J", "energy_residual")
OUT_FOLDER = "so-far"


def read_rows(folder: Path) -> tuple[Path, list[dict]]:
    """(the history file, its rows as floats) of the run folder: history.csv, else history.csv.partial."""
    if not folder.is_dir():
        raise ConfigError(f"triaxial-plot: {folder} is not a folder")
    path = folder / "history.csv"
    if not path.is_file():
        path = folder / "history.csv.partial"
    if not path.is_file():
        raise ConfigError(f"triaxial-plot: {folder} has no history.csv or history.csv.partial (not a fdem triaxial run folder)")
    with path.open(newline="") as f:
        raw = list(csv.DictReader(f))
    if not raw:
        raise ConfigError(f"triaxial-plot: {path} has no history rows yet")
    missing = [k for k in NEEDED if k not in raw[0]]
    if missing:
        raise ConfigError(f"triaxial-plot: {path} is not the history of a triaxial test (no column {', '.join(missing)})")
    rows = []
    for n, r in enumerate(raw):
        try:
            if None in r or None in r.values():
                raise ValueError("not the header's columns")
            rows.append({k: float(v) for k, v in r.items()})
        except ValueError:
            if n == len(raw) - 1:  # a row cut short: the run writing it as we read
                break
            raise ConfigError(f"triaxial-plot: {path} row {n + 2} does not have the header's numeric columns") from None
    return path, rows


def cie_count(rows: list[dict]) -> int:
    """The CIEs of the model, from a row with broken ones (broken_cie / broken_fraction); 0 if none broke yet."""
    for r in reversed(rows):
        if r.get("broken_fraction", 0.0) > 0.0:
            return int(round(r["broken_cie"] / r["broken_fraction"]))
    return 0


def plot_so_far(folder) -> dict:
    """Draws RUN/so-far/*.png and returns what it measured of the shearing so far."""
    from fdem.analysis import triaxial as tx
    from fdem.experiments import triaxial_figures as figs

    folder = Path(folder)
    path, rows = read_rows(folder)
    shear = figs.shear_rows(rows)
    if len(shear) < 5:
        raise ConfigError(f"triaxial-plot: {path}: {len(shear)} rows of shearing so far, at least 5 needed "
                          f"(the run is consolidating: {len(rows)} rows)")
    pressure = None
    cfg = folder / "config.toml"
    if cfg.is_file():
        try:
            pressure = float(tomllib.loads(cfg.read_text())["triaxial"]["pressure"])
        except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError):
            pressure = None  # the analysis then takes sigma_3 from the history
    out = folder / OUT_FOLDER
    out.mkdir(exist_ok=True)
    last = shear[-1]
    label = f"{folder.name}: so far, to eps_a = {100 * last['eps_a']:.2f} % (step {int(last['steps'])})"
    written = []
    figs.plot_stress_strain(out / "stress_strain.png", shear, label)
    written.append("stress_strain.png")
    n_cie = cie_count(rows) if "broken_cie" in rows[0] else 0
    if n_cie:
        figs.plot_breakage(out / "breakage.png", shear, n_cie, label)
        written.append("breakage.png")
    figs.plot_energies(out / "energy_increments.png", shear, label)
    written.append("energy_increments.png")
    res = {"history": path.name, "rows": len(rows), "shear_rows": len(shear), "steps": int(last["steps"]),
           "eps_a": last["eps_a"], "q_Pa": last["q_Pa"], "eps_v": last["eps_v"],
           "energy_residual": last["energy_residual"], "broken_cie": int(last.get("broken_cie", 0)),
           "n_cie": n_cie, "figures": written, "out": str(out)}
    top = max(shear, key=lambda r: r["q_Pa"])  # the largest row, unsmoothed: known however short the shearing
    res["q_max_row_Pa"], res["eps_a_at_q_max_row"] = top["q_Pa"], top["eps_a"]
    try:
        s = tx.summarize(shear, sigma_3=pressure)
        res.update({k: s[k] for k in ("q_peak_Pa", "eps_a_peak", "E_i_Pa", "phi_p_deg", "psi_max_deg") if k in s})
    except ConfigError as e:  # too short a shearing for the smoothed quantities
        res["analysis"] = f"not analysed: {e}"
    return res


def add_parser(sub, common=None) -> None:
    p = sub.add_parser("triaxial-plot", help="the history figures and analysis of a triaxial run so far (docs/triaxial.md)")
    p.add_argument("run", help="the folder of a fdem triaxial run (finished, running or killed)")
    p.set_defaults(func=_command)


def _fmt(v, scale=1.0, spec=".3g") -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(scale * v, spec)


def _command(args) -> int:
    r = plot_so_far(args.run)
    print(f"triaxial-plot: {r['history']}, {r['shear_rows']} rows of shearing: eps_a = {100 * r['eps_a']:.3f} % "
          f"(step {r['steps']}), q = {_fmt(r['q_Pa'], 1e-6)} MPa, eps_v = {100 * r['eps_v']:.3f} %, "
          f"broken CIEs {r['broken_cie']}, energy residual {r['energy_residual']:.2e}")
    if "q_peak_Pa" in r:
        print(f"so far: q_peak = {_fmt(r['q_peak_Pa'], 1e-6)} MPa at eps_a = {_fmt(r.get('eps_a_peak'), 100)} %, "
              f"E_i = {_fmt(r.get('E_i_Pa'), 1e-6)} MPa, phi_p = {_fmt(r.get('phi_p_deg'))} deg, psi_max = {_fmt(r.get('psi_max_deg'))} deg")
    else:
        print(f"so far: largest row q = {_fmt(r['q_max_row_Pa'], 1e-6)} MPa at eps_a = {_fmt(r['eps_a_at_q_max_row'], 100)} %; {r['analysis']}")
    print(f"figures: {', '.join(r['figures'])} in {r['out']}")
    return 0
