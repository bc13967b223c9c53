# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Grain-strength statistics: the Weibull modulus against the CIE strength scatter
#
# A 30-run crushing campaign of the default sphere gives m = 47 (`docs/crushing.md`), while
# crushed sand and rock grains give m of about 2-10: with independent CIE strengths of CoV 0.2 a
# crack averages the scatter of the many CIEs it cuts. This study runs `fdem weibull` campaigns
# (`fdem.campaigns.weibull_campaign`) in three parts:
#
# 1. **scatter**: every combination of the CoV of the CIE tensile strength, `cohesive.ft_cov`,
#    and the correlation length of the strength field, `cohesive.correlation_length` (0:
#    independent draws; > 0: weak zones spanning several CIEs, `fdem/physics/strength_field.py`),
#    on the 12 mm P2 mesh of the 60 mm sphere;
# 2. **mesh**: the case chosen from part 1 (`CHOSEN`) again at the paper's h = 10 mm;
# 3. **size** (Eq. 14, run first; its 60 mm runs are the chosen case of part 1): the chosen case
#    at d = 30, 60 and 120 mm on meshes equal up to scale
#    (`--mesh-scaling similar`: h/d fixed), so that a strength that changes with d is not a mesh
#    effect: the lengths that do not scale are the correlation length and the fracture energies.
#
# The fracture energies scale with the strength (`cohesive.energy_scaling = "hillerborg"`), so
# that no CIE of the upper tail snaps back and no run is refused or truncated. Per campaign: m,
# sigma_0, the KS test, the excluded runs, the number of major fragments (the paper's splitting
# pattern: three major pieces) and the largest fragment. Outputs in OUT: weibull_study.csv,
# weibull_study.png, one campaign folder per case (resumable: finished runs are read back;
# `mpirun -n P` splits each campaign's runs over the ranks).
#
# Runtime: ~20-30 s per run on the 12 mm mesh, ~80 s at 10 mm, on a shared core; 300 runs, about 2.5 core-hours.
# `FDEM_DEMO_QUICK=1`: one size campaign of 3 coarse runs at 2 diameters, ~1 minute.

# %%
import copy
import csv
import json
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np

from fdem import config
from fdem.analysis import weibull
from fdem.campaigns import weibull_campaign
from fdem.experiments.crushing import CRUSH

QUICK = os.environ.get("FDEM_DEMO_QUICK") == "1"
OUT = Path(os.environ.get("FDEM_DEMO_OUT", "results")) / "weibull_study"
H_GRID = 0.02 if QUICK else 0.012          # the scatter grid's mesh [m]
COVS = [0.5] if QUICK else [0.1, 0.2, 0.5, 1.0]
LENGTHS = [0.0] if QUICK else [0.0, 0.015]
CHOSEN = (0.5, 0.0) if QUICK else (1.0, 0.015)  # (ft_cov, correlation length [m]) of parts 2 and 3
H_MESH = [] if QUICK else [0.010]
DIAMETERS = [0.06, 0.12] if QUICK else [0.03, 0.06, 0.12]
RUNS = 3 if QUICK else 30
sets = ["output.field_interval=-1.0", "output.progress=false", "run.threads=1", 'cohesive.energy_scaling="hillerborg"']
base = config.load(CRUSH, None, sets, 0)
D_BASE = base["mesh"]["diameter"]  # 60 mm: the scatter grid's grain


def case_config(cov: float, length: float, h: float) -> dict:
    cfg = copy.deepcopy(base)
    cfg["cohesive"].update(ft_cov=cov, correlation_length=length)
    cfg["mesh"]["h"] = h
    return cfg


def fragments_of(folder: Path, d: float) -> dict:
    """Mean number of major fragments (>= 5 % of the volume) and mean largest fragment of the
    broken runs at diameter d."""
    runs = [json.loads(p.read_text()) for p in sorted((folder / weibull_campaign.diameter_folder(d)).glob("run_*/summary.json"))]
    broken = [s for s in runs if s.get("failed")]
    if not broken:
        return {"mean_major_fragments": None, "mean_largest_fragment": None}
    return {"mean_major_fragments": float(np.mean([s["n_major_fragments"] for s in broken])),
            "mean_largest_fragment": float(np.mean([max(s["fragment_volume_fractions"]) for s in broken]))}


results = []


def record(part: str, name: str, cfg: dict, res: dict) -> None:
    for per in res["per_diameter"]:
        d = per["diameter_m"]
        row = {"part": part, "case": name, "ft_cov": cfg["cohesive"]["ft_cov"],
               "correlation_length_m": cfg["cohesive"]["correlation_length"], "diameter_m": d,
               "mesh_h_m": per["mesh_h_m"], "m": per.get("m"), "sigma0_Pa": per.get("sigma0_Pa"),
               "ks_p": per.get("ks_p"), "n": per.get("n"), "cov_sigma": per.get("cov_sigma"),
               "excluded": len(res["failed_runs"]) + len(res["unbroken_runs"]),
               "strengths_truncated": res["strengths_truncated"], **fragments_of(OUT / name, d)}
        results.append(row)
        print(f"{name} d = {d * 1e3:g} mm: m = {row['m']}, sigma_0 = {row['sigma0_Pa']}, excluded {row['excluded']}, "
              f"major fragments {row['mean_major_fragments']}", flush=True)


# %% [markdown]
# ## The campaigns

# %%
# part 3, sizes on similar meshes (h/d = H_GRID / D_BASE), runs first: its 60 mm runs are the
# chosen case of the scatter grid (the same seeds and mesh), read from it rather than run twice
size_name = f"size-cov{CHOSEN[0]:g}-l{CHOSEN[1] * 1e3:g}mm-similar"
size_res = weibull_campaign.run_campaign(case_config(*CHOSEN, H_GRID), OUT / size_name, runs=RUNS, diameters=DIAMETERS,
                                         mesh_scaling="similar", log=lambda *a: None)
rows = []  # (part, folder, config, the campaign's result)
for length in LENGTHS:  # part 1: the scatter grid
    for cov in COVS:
        cfg = case_config(cov, length, H_GRID)
        if (cov, length) == CHOSEN:
            rows.append(("scatter", size_name, cfg, size_res and
                         {**size_res, "per_diameter": [r for r in size_res["per_diameter"] if r["diameter_m"] == D_BASE]}))
            continue
        name = f"cov{cov:g}-l{length * 1e3:g}mm-h{H_GRID * 1e3:g}mm"
        rows.append(("scatter", name, cfg, weibull_campaign.run_campaign(cfg, OUT / name, runs=RUNS, log=lambda *a: None)))
for h in H_MESH:  # part 2: the chosen case on another mesh
    cfg, name = case_config(*CHOSEN, h), f"cov{CHOSEN[0]:g}-l{CHOSEN[1] * 1e3:g}mm-h{h * 1e3:g}mm"
    rows.append(("mesh", name, cfg, weibull_campaign.run_campaign(cfg, OUT / name, runs=RUNS, log=lambda *a: None)))
rows.append(("size", size_name, case_config(*CHOSEN, H_GRID), size_res))
for part, name, cfg, res in rows:
    if res:  # rank 0
        record(part, name, cfg, res)

# %% [markdown]
# ## m against the scatter, and sigma_0 against the size

# %%
if results:
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "weibull_study.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(results[0]))
        w.writeheader()
        w.writerows(results)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5))
    for length in LENGTHS:
        sel = [r for r in results if r["part"] == "scatter" and r["correlation_length_m"] == length and r["m"] is not None]
        ax.plot([r["ft_cov"] for r in sel], [r["m"] for r in sel], "o-",
                label=("independent CIEs" if length == 0 else f"correlated over {length * 1e3:g} mm") + f", h = {H_GRID * 1e3:g} mm")
    for r in (r for r in results if r["part"] == "mesh" and r["m"] is not None):
        ax.plot([r["ft_cov"]], [r["m"]], "s", ms=9, mfc="none", label=f"{r['case']}")
    ax.axhspan(2, 10, color="0.9", label="crushed sand and rock grains (m = 2-10)")
    ax.set_xlabel("CoV of the CIE tensile strength")
    ax.set_ylabel("Weibull modulus m of the grain strength (d = 60 mm)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    size = [r for r in results if r["part"] == "size" and r["m"] is not None]
    if len(size) >= 2:
        d = np.array([r["diameter_m"] for r in size])
        s0 = np.array([r["sigma0_Pa"] for r in size])
        slope, m_implied = weibull.size_effect(d, s0)
        bx.loglog(d * 1e3, s0 / 1e6, "o", label=f"sigma_0 of each {RUNS}-run campaign")
        dd = np.geomspace(d.min(), d.max(), 20)
        c = np.exp(np.mean(np.log(s0) - slope * np.log(d)))
        bx.loglog(dd * 1e3, c * dd**slope / 1e6, "-", label=f"fit: slope {slope:.3f} (m implied {m_implied:.2f})")
        m_mean = np.mean([r["m"] for r in size])
        c14 = np.exp(np.mean(np.log(s0) + 3.0 / m_mean * np.log(d)))  # through the points' centre in log-log
        bx.loglog(dd * 1e3, c14 * dd ** (-3.0 / m_mean) / 1e6, "--",
                  label=f"Eq. 14 with the campaigns' mean m = {m_mean:.2f}: slope -3/m")
        for axis in (bx.xaxis, bx.yaxis):
            axis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
            axis.set_minor_formatter(matplotlib.ticker.ScalarFormatter())
        bx.set_xlabel("grain diameter d [mm] (meshes equal up to scale)")
        bx.set_ylabel("sigma_0 [MPa]")
        bx.grid(alpha=0.3, which="both")
        bx.legend(fontsize=8)
        bx.set_title(f"size effect: ft_cov = {CHOSEN[0]:g}, correlation length {CHOSEN[1] * 1e3:g} mm", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "weibull_study.png", dpi=110)
    print(f"wrote {OUT / 'weibull_study.csv'} and {OUT / 'weibull_study.png'}")

# %% [markdown]
# ## Checks
# Every campaign has a fit, no run was excluded, and with the scaled fracture energies no
# strength was truncated; the size campaign's meshes are equal up to scale.

# %%
if results:
    assert all(r["m"] is not None and r["excluded"] == 0 and r["strengths_truncated"] == 0 for r in results), results
    size = [r for r in results if r["part"] == "size"]
    assert len(size) == len(DIAMETERS) and np.allclose([r["mesh_h_m"] / r["diameter_m"] for r in size],
                                                        H_GRID / D_BASE, rtol=1e-12), size
    print("checks passed")
