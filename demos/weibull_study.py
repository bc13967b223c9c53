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
# crack averages the scatter of the many CIEs it cuts. This study runs a `fdem weibull` campaign
# for each combination of
#
# - the CoV of the CIE tensile strength, `cohesive.ft_cov`;
# - the correlation length of the strength field, `cohesive.correlation_length` (0: independent
#   draws; > 0: weak zones spanning several CIEs, `fdem/physics/strength_field.py`);
#
# with the fracture energies scaled with the strength (`cohesive.energy_scaling = "hillerborg"`),
# so that no CIE of the upper tail snaps back and no run is refused or truncated. Per campaign:
# m, sigma_0, the KS test, the excluded runs and the mean number of major fragments (the
# paper's splitting pattern: three major pieces). Outputs in OUT: weibull_study.csv,
# weibull_study.png, one campaign folder per case (resumable; `mpirun -n P` splits the runs).
#
# Runtime: ~30 runs x 70-100 s per case on one core (hours for the grid);
# `FDEM_DEMO_QUICK=1`: one case of 3 coarse runs.

# %%
import copy
import csv
import json
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from fdem import config
from fdem.campaigns import weibull_campaign
from fdem.experiments.crushing import CRUSH

QUICK = os.environ.get("FDEM_DEMO_QUICK") == "1"
OUT = Path(os.environ.get("FDEM_DEMO_OUT", "results")) / "weibull_study"
COVS = [0.5] if QUICK else [0.2, 0.5, 1.0]
LENGTHS = [0.0] if QUICK else [0.0, 0.015]
RUNS = 3 if QUICK else 30
sets = ["output.field_interval=-1.0", "output.progress=false", "run.threads=1", 'cohesive.energy_scaling="hillerborg"']
if QUICK:
    sets.append("mesh.h=0.02")
base = config.load(CRUSH, None, sets, 0)

# %% [markdown]
# ## The campaigns

# %%
results = []
for length in LENGTHS:
    for cov in COVS:
        cfg = copy.deepcopy(base)
        cfg["cohesive"].update(ft_cov=cov, correlation_length=length)
        name = f"cov{cov:g}-l{length * 1e3:g}mm"
        res = weibull_campaign.run_campaign(cfg, OUT / name, runs=RUNS, log=lambda *a: None)
        if not res:  # not rank 0
            continue
        per_run = [json.loads(p.read_text()) for p in sorted((OUT / name).glob("d*/run_*/summary.json"))]
        majors = [s["n_major_fragments"] for s in per_run if s.get("failed")]
        results.append({"case": name, "ft_cov": cov, "correlation_length_m": length, "m": res.get("m"),
                        "sigma0_Pa": res.get("sigma0_Pa"), "ks_p": res.get("ks_p"), "n": res.get("n"),
                        "excluded": len(res["failed_runs"]) + len(res["unbroken_runs"]),
                        "strengths_truncated": res["strengths_truncated"],
                        "mean_major_fragments": sum(majors) / len(majors) if majors else None})
        print(f"{name}: m = {res.get('m')}, sigma_0 = {res.get('sigma0_Pa')}, excluded {results[-1]['excluded']}, "
              f"major fragments {results[-1]['mean_major_fragments']}", flush=True)

# %% [markdown]
# ## m against the scatter

# %%
if results:
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "weibull_study.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(results[0]))
        w.writeheader()
        w.writerows(results)
    fig, ax = plt.subplots(figsize=(7, 5))
    for length in LENGTHS:
        sel = [r for r in results if r["correlation_length_m"] == length and r["m"] is not None]
        ax.plot([r["ft_cov"] for r in sel], [r["m"] for r in sel], "o-",
                label="independent CIEs" if length == 0 else f"correlated over {length * 1e3:g} mm")
    ax.axhspan(2, 10, color="0.9", label="crushed sand and rock grains (m = 2-10)")
    ax.set_xlabel("CoV of the CIE tensile strength")
    ax.set_ylabel("Weibull modulus m of the grain strength")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "weibull_study.png", dpi=110)
    print(f"wrote {OUT / 'weibull_study.csv'} and {OUT / 'weibull_study.png'}")

# %% [markdown]
# ## Checks
# Every campaign has a fit, and with the scaled fracture energies no strength was truncated.

# %%
if results:
    assert all(r["m"] is not None and r["strengths_truncated"] == 0 for r in results), results
    print("checks passed")
