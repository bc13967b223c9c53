"""Figures of a triaxial series (fdem.campaigns.triaxial_series), from SeriesRuns
(fdem.analysis.triaxial_series). Each is written only when the series has the runs for it.

pressure_series.png      q, eps_v, the dilatancy index -d eps_v/d eps_a and the broken fraction
                         against eps_a per confining pressure, breakable and unbreakable (Figs. 12, 13, 15)
stress_dilatancy.png     q/p against -d eps_v/d eps_d with the pooled line and M (Fig. 11)
moduli_strength.png      E_i, E_50 (power laws) and phi_p, psi_max (exponentials) against sigma_3 (Figs. 16, 17)
crushability_series.png  q, eps_v and the broken fraction against eps_a per CIE strength (Fig. 18)
net_compaction.png       eps_v breakable - unbreakable against the broken fraction (Fig. 19)
gradation.png            grain and fragment size distributions before and after (beyond the paper)

Plots show mm, MPa, % and degrees; the data are SI.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from fdem.analysis import breakage
from fdem.analysis import triaxial as tx
from fdem.analysis import triaxial_series as ts


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path) -> str:
    tmp = path.with_name(path.name + ".tmp")
    fig.tight_layout()
    fig.savefig(tmp, dpi=110, format="png")
    _plt().close(fig)
    os.replace(tmp, path)
    return path.name


def _label(ax, xlabel: str, ylabel: str, title: str, legend_size: int = 8) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=legend_size)


def write_all(out: Path, runs: list[ts.SeriesRun], base_cfg: dict) -> list[str]:
    s = base_cfg["series"]
    by_kind = {k: ts.pressure_runs(runs, k) for k in ("breakable", "unbreakable")}
    written = []
    if any(by_kind.values()):
        written.append(pressure_series(out / "pressure_series.png", by_kind))
        written.append(stress_dilatancy(out / "stress_dilatancy.png", by_kind))
    if sum(len({r.sigma_3 for r in v}) >= 2 for v in by_kind.values()):
        written.append(moduli_strength(out / "moduli_strength.png", runs))
    p0 = s["strength_pressure"]
    strength_runs = sorted({r.ft_mean: r for r in runs if r.breakable and math.isclose(r.sigma_3, p0)
                            and "rate" not in r.name and "-h" not in r.name}.values(), key=lambda r: r.ft_mean)
    if len(strength_runs) >= 2:
        written.append(crushability_series(out / "crushability_series.png", strength_runs))
    pairs = [(b, u) for b in by_kind["breakable"] for u in by_kind["unbreakable"] if math.isclose(b.sigma_3, u.sigma_3)]
    if pairs:
        written.append(net_compaction(out / "net_compaction.png", pairs))
    with_fragments = [r for r in by_kind["breakable"] if "fragment_volumes_m3" in r.summary]
    if with_fragments:
        written.append(gradation(out / "gradation.png", with_fragments))
    return written


def _colors(n: int):
    cmap = _plt().get_cmap("viridis")
    return [cmap(0.1 + 0.8 * k / max(n - 1, 1)) for k in range(n)]


def pressure_series(path: Path, by_kind: dict) -> str:
    plt = _plt()
    kinds = [k for k in ("breakable", "unbreakable") if by_kind.get(k)]
    fig, axes = plt.subplots(4, len(kinds), figsize=(6 * len(kinds), 13), squeeze=False)
    for c, kind in enumerate(kinds):
        runs = by_kind[kind]
        for r, color in zip(runs, _colors(len(runs))):
            h = r.history
            lab = f"$\\sigma_3$ = {r.sigma_3 / 1e6:g} MPa"
            ea = 100 * h["eps_a"]
            axes[0, c].plot(ea, h["q_Pa"] / 1e6, color=color, label=lab)
            axes[1, c].plot(ea, 100 * h["eps_v"], color=color, label=lab)
            grid, D = tx.dilatancy_index(h["eps_a"], h["eps_v"])
            axes[2, c].plot(100 * grid, D, color=color, label=lab)
            if "broken_fraction" in h:
                axes[3, c].plot(ea, 100 * h["broken_fraction"], color=color, label=lab)
        axes[0, c].set_title(f"{kind} assembly")
        for ax, yl in zip(axes[:, c], ("q [MPa]", r"$\varepsilon_v$ [%] (compaction +)",
                                       r"$-d\varepsilon_v/d\varepsilon_a$ (dilation +)", "broken CIEs [%]")):
            ax.set_ylabel(yl)
            ax.set_xlabel(r"$\varepsilon_a$ [%]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        axes[2, c].axhline(0.0, color="k", lw=0.6)
        if kind == "unbreakable":
            axes[3, c].set_visible(False)  # no CIEs
    return _save(fig, path)


def stress_dilatancy(path: Path, by_kind: dict) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5))
    for kind, marker in (("breakable", "o"), ("unbreakable", "s")):
        runs = by_kind.get(kind) or []
        if not runs:
            continue
        pooled = ts.pooled_stress_dilatancy(runs)
        for r, color in zip(runs, _colors(len(runs))):
            h = r.history
            try:
                sd = tx.stress_dilatancy(h["eps_a"], h["q_Pa"], h["p_Pa"], h["eps_v"])
            except Exception:
                continue
            lo, hi = sd.fit_range
            m = (sd.eps_a >= lo) & (sd.eps_a <= hi)
            ax.plot(sd.dilatancy[m], sd.eta[m], marker, ms=3, color=color, mfc="none" if kind == "unbreakable" else color,
                    label=f"{kind}, {r.sigma_3 / 1e6:g} MPa")
        if "M" in pooled:
            d = np.linspace(*ax.get_xlim(), 20)
            ax.plot(d, pooled["M"] + pooled["k"] * d, "-" if kind == "breakable" else "--", color="k",
                    label=f"{kind}: q/p = {pooled['M']:.2f} + {pooled['k']:.2f} d (r² {pooled['r2']:.2f})")
    ax.axvline(0.0, color="k", lw=0.6)
    _label(ax, r"dilatancy $d = -d\varepsilon_v/d\varepsilon_d$", r"stress ratio $\eta = q/p$",
           "stress-dilatancy (Fig. 11); M = q/p at d = 0", 7)
    return _save(fig, path)


def moduli_strength(path: Path, runs: list[ts.SeriesRun]) -> str:
    plt = _plt()
    fits = ts.pressure_fits(runs)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for kind, marker in (("breakable", "o"), ("unbreakable", "s")):
        mine = ts.pressure_runs(runs, kind)
        if not mine:
            continue
        rows = [tx.summarize(r.history, sigma_3=r.sigma_3) for r in mine]
        s3 = np.array([r.sigma_3 for r in mine])
        x = np.linspace(0.8 * s3.min(), 1.2 * s3.max(), 50)
        for key, name, ls in (("E_i_Pa", "E_i", "-"), ("E_50_Pa", "E_50", ":")):
            axes[0].plot(s3 / 1e6, [r[key] / 1e6 for r in rows], marker, label=f"{name}, {kind}")
            f = fits[kind].get(name, {})
            if "K" in f:
                axes[0].plot(x / 1e6, tx.power_law(x, f["K"], f["n"]) / 1e6, ls, color="k", lw=0.8,
                             label=f"{name} {kind}: K = {f['K']:.0f}, n = {f['n']:.2f}")
        for key, name, ls in (("phi_p_deg", "phi_p", "-"), ("psi_max_deg", "psi_max", ":")):
            axes[1].plot(s3 / 1e6, [r[key] for r in rows], marker, label=f"{name}, {kind}")
            f = fits[kind].get(name, {})
            if "y_inf_deg" in f:
                axes[1].plot(x / 1e6, tx.exponential(x, f["y_inf_deg"], f["delta_deg"], f["sigma_ref_Pa"]), ls, color="k", lw=0.8)
    axes[0].set_ylabel("modulus [MPa]")
    axes[0].set_title(r"$E_i$, $E_{50}$ against $\sigma_3$: $E = K p_a (\sigma_3/p_a)^n$ (Fig. 16)")
    axes[1].set_ylabel("angle [deg]")
    axes[1].set_title(r"$\varphi_p$, $\psi_{max}$ against $\sigma_3$ (Fig. 17)")
    for ax in axes:
        ax.set_xlabel(r"$\sigma_3$ [MPa]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path)


def crushability_series(path: Path, runs: list[ts.SeriesRun]) -> str:
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    for r, color in zip(runs, _colors(len(runs))):
        h = r.history
        lab = f"$f_t$ = {r.ft_mean / 1e6:g} MPa"
        axes[0].plot(100 * h["eps_a"], h["q_Pa"] / 1e6, color=color, label=lab)
        axes[1].plot(100 * h["eps_a"], 100 * h["eps_v"], color=color, label=lab)
        if "broken_fraction" in h:
            axes[2].plot(100 * h["eps_a"], 100 * h["broken_fraction"], color=color, label=lab)
    for ax, yl in zip(axes, ("q [MPa]", r"$\varepsilon_v$ [%] (compaction +)", "broken CIEs [%]")):
        ax.set_xlabel(r"$\varepsilon_a$ [%]")
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title(f"crushability series at {runs[0].sigma_3 / 1e6:g} MPa (Fig. 18)")
    return _save(fig, path)


def net_compaction(path: Path, pairs) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5))
    for (b, u), color in zip(pairs, _colors(len(pairs))):
        _, bf, dev = ts.net_compaction(b, u)
        ax.plot(100 * bf, 100 * dev, "o-", ms=3, color=color, label=f"$\\sigma_3$ = {b.sigma_3 / 1e6:g} MPa")
    _label(ax, "broken CIEs [%]", r"$\varepsilon_v$ breakable $-$ unbreakable [%] (net compaction +)",
           "volumetric compaction from breakage (Fig. 19)")
    return _save(fig, path)


def gradation(path: Path, runs: list[ts.SeriesRun]) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5))
    before = breakage.gradation_from_volumes(np.asarray(runs[0].summary["particle_volumes_m3"]))
    ax.step(1e3 * before.d_m, 100 * before.passing, where="post", color="k", lw=1.5, label="grains before")
    for r, color in zip(runs, _colors(len(runs))):
        g = breakage.gradation_from_volumes(np.asarray(r.summary["fragment_volumes_m3"]))
        ax.step(1e3 * g.d_m, 100 * g.passing, where="post", color=color, label=f"after, {r.sigma_3 / 1e6:g} MPa")
    ax.set_xscale("log")
    _label(ax, "equivalent diameter [mm] (log scale)", "mass passing [%]", "size distribution before and after the test")
    return _save(fig, path)
