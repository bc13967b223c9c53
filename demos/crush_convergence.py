# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Convergence of the crushing test: mesh size and penalty factor
#
# The crushing test (`fdem crush`, `docs/crushing.md`) on the default sphere, run again
#
# 1. against the element size h: 10-node tets at h = 12, 10, 8, 6.5 and 5 mm, and 4-node tets
#    with about the same number of nodes (h_P1 = (4/10)^(1/3) h: a P2 tet has 10 nodes, a P1 tet
#    4, and the tet count goes as h^-3), alpha = 50;
# 2. against the penalty factor alpha of Eq. 4-5 (10 to 500) at h = 10 mm, P2;
#
# each with a few seeds (the CIE strengths), and records per run the peak force, the platen
# travel at the peak, the number of major fragments (>= 5 % of the volume), the fracture energy
# E_d and the broken CIE area. Every run has its own folder and is read back when the study is
# run again (resumable; the cheapest runs first); under `mpirun -n P` the runs split over the ranks (fdem.campaigns.sweep).
# Outputs in OUT: crush_convergence.csv (per run), crush_convergence_cases.csv (per case: the mean over the
# seeds, min and max) and crush_convergence.png.
#
# Runtime: hours for the full study (h = 5 mm P2 is ~8x the default run's 673 tets);
# `FDEM_DEMO_QUICK=1`: three coarse runs, ~1 minute.

# %%
import copy
import csv
import math
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from fdem import config
from fdem.campaigns import sweep
from fdem.experiments.crushing import CRUSH, run_crush

QUICK = os.environ.get("FDEM_DEMO_QUICK") == "1"
OUT = Path(os.environ.get("FDEM_DEMO_OUT", "results")) / "crush_convergence"
P1_OF_P2 = (4.0 / 10.0) ** (1.0 / 3.0)   # h of the P1 mesh with the node count of the P2 mesh at h
H = [0.02] if QUICK else [0.012, 0.010, 0.008, 0.0065, 0.005]
ALPHAS = [20.0, 50.0] if QUICK else [10.0, 20.0, 50.0, 100.0, 200.0, 500.0]
H_ALPHA = 0.02 if QUICK else 0.010
SEEDS = [0] if QUICK else [0, 1, 2]
base = config.load(CRUSH, None, ["output.field_interval=-1.0", "output.progress=false", "run.threads=1"], 0)

# %% [markdown]
# ## The runs

# %%
def case(order: int, h: float, alpha: float, seed: int) -> sweep.Job:
    cfg = copy.deepcopy(base)
    cfg["mesh"].update(order=order, h=float(h))
    cfg["cohesive"]["alpha"] = float(alpha)
    cfg["run"]["seed"] = seed
    name = f"P{order}-h{h * 1e3:.2f}mm-alpha{alpha:g}-seed{seed}"
    return sweep.Job(name, cfg, {"seed": seed})


jobs = {}
for seed in SEEDS:
    for h in H:
        for order, hh in ((2, h), (1, P1_OF_P2 * h)):
            j = case(order, hh, 50.0, seed)
            jobs[j.name] = j
    for alpha in ALPHAS:
        j = case(2, H_ALPHA, alpha, seed)
        jobs[j.name] = j
comm = sweep.default_comm()
sweep.prepare(OUT, base, comm, describe=f"crush convergence: {len(jobs)} runs in {OUT}/")


def cost(job: sweep.Job) -> float:
    """Relative cost of a run: nodes (10 or 4 per tet, tets ~ h^-3) x steps (~ 1/dt ~ sqrt(alpha) / h)."""
    m, c = job.cfg["mesh"], job.cfg["cohesive"]
    return (10.0 if m["order"] == 2 else 4.0) * m["h"] ** -4 * math.sqrt(c["alpha"])


# the cheapest runs first: a study stopped part way has every seed of the coarse meshes and alphas
records = sweep.run_jobs(sorted(jobs.values(), key=cost), OUT, run_crush, comm)
if comm.Get_rank() != 0:
    raise SystemExit(0)

# %% [markdown]
# ## The table

# %%
KEYS = ["order", "h_m", "alpha", "seed", "n_cells", "n_nodes", "n_cie", "peak_force_N", "disp_at_peak_m",
        "n_major_fragments", "Ed_J", "broken_area_m2", "broken_cie", "energy_residual_max", "wall_s", "status"]
rows = []
for r in records:
    j = jobs[r["name"]]
    row = {"order": j.cfg["mesh"]["order"], "h_m": j.cfg["mesh"]["h"], "alpha": j.cfg["cohesive"]["alpha"],
           "seed": j.cfg["run"]["seed"], "status": r["status"]}
    if r["status"] == "ok":
        row.update({k: r["summary"].get(k) for k in KEYS if k not in row})
    rows.append(row)
with open(OUT / "crush_convergence.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=KEYS)
    w.writeheader()
    w.writerows(rows)
ok = [r for r in rows if r["status"] == "ok"]
print(f"{len(ok)} of {len(rows)} runs finished")
for r in ok:
    print(f"P{r['order']} h {1e3 * r['h_m']:5.2f} mm alpha {r['alpha']:5g} seed {r['seed']}: {r['n_cells']:6d} tets, "
          f"peak {r['peak_force_N'] / 1e3:6.2f} kN at {1e3 * r['disp_at_peak_m']:.3f} mm, {r['n_major_fragments']} major "
          f"fragments, E_d {r['Ed_J']:.3f} J, broken area {1e4 * r['broken_area_m2']:.1f} cm^2")

# %% [markdown]
# ## Per case: the mean over the seeds and its spread
# One seed is one draw of the CIE strengths: a mesh "converges" only as far as the change of
# the mean from one mesh to the next falls below the spread of the seeds on each.

# %%
CASE_KEYS = ["peak_force_N", "disp_at_peak_m", "Ed_J", "broken_area_m2", "n_major_fragments", "wall_s"]
cases = {}
for r in ok:
    cases.setdefault((r["order"], r["h_m"], r["alpha"]), []).append(r)
case_rows = []
for (order, h, alpha), rs in sorted(cases.items(), key=lambda kv: (kv[0][0], kv[0][2], -kv[0][1])):
    row = {"order": order, "h_m": h, "alpha": alpha, "seeds": len(rs), "n_cells": rs[0]["n_cells"], "n_nodes": rs[0]["n_nodes"]}
    for k in CASE_KEYS:
        v = [float(x[k]) for x in rs]
        row.update({f"{k}_mean": sum(v) / len(v), f"{k}_min": min(v), f"{k}_max": max(v)})
    case_rows.append(row)
with open(OUT / "crush_convergence_cases.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(case_rows[0]) if case_rows else ["order"])
    w.writeheader()
    w.writerows(case_rows)
coarser = {}  # order -> the mean peak of the previous (coarser) mesh of the alpha = 50 series
for c in case_rows:
    change = ""
    if c["alpha"] == 50.0:
        prev = coarser.get(c["order"])
        change = "" if prev is None else f", {100 * (c['peak_force_N_mean'] / prev - 1):+.1f} % from the coarser mesh"
        coarser[c["order"]] = c["peak_force_N_mean"]
    print(f"P{c['order']} h {1e3 * c['h_m']:5.2f} mm alpha {c['alpha']:5g}, {c['seeds']} seeds: peak "
          f"{c['peak_force_N_mean'] / 1e3:.2f} kN ({c['peak_force_N_min'] / 1e3:.2f}-{c['peak_force_N_max'] / 1e3:.2f}), "
          f"E_d {c['Ed_J_mean']:.3f} J, major fragments {c['n_major_fragments_mean']:.1f}, wall {c['wall_s_mean']:.0f} s{change}")

# %% [markdown]
# ## Against h (at the node count of the P2 mesh) and against alpha

# %%
fig, axes = plt.subplots(2, 3, figsize=(15, 8))
panels = [("peak_force_N", 1e-3, "peak force [kN]"), ("disp_at_peak_m", 1e3, "travel at the peak [mm]"),
          ("Ed_J", 1.0, "fracture energy E_d [J]")]
for c, (key, scale, label) in enumerate(panels):
    for order, marker in ((2, "o"), (1, "s")):
        sel = sorted((r for r in ok if r["order"] == order and r["alpha"] == 50.0), key=lambda r: r["n_nodes"])
        nodes = [r["n_nodes"] for r in sel]
        line = axes[0, c].plot(nodes, [scale * r[key] for r in sel], marker, mfc="none", label=f"P{order}, alpha = 50")
        mean = [m for m in case_rows if m["order"] == order and m["alpha"] == 50.0]
        axes[0, c].plot([m["n_nodes"] for m in mean], [scale * m[f"{key}_mean"] for m in mean], "-", color=line[0].get_color(),
                        label=f"P{order}, mean over the seeds")
    axes[0, c].set_xscale("log")
    axes[0, c].set_xlabel("nodes (broken layout)")
    sel = [r for r in ok if r["order"] == 2 and r["h_m"] == H_ALPHA]
    axes[1, c].plot([r["alpha"] for r in sel], [scale * r[key] for r in sel], "o", mfc="none")
    mean = sorted((m for m in case_rows if m["order"] == 2 and m["h_m"] == H_ALPHA), key=lambda m: m["alpha"])
    axes[1, c].plot([m["alpha"] for m in mean], [scale * m[f"{key}_mean"] for m in mean], "-", color="C0")
    axes[1, c].set_xscale("log")
    axes[1, c].set_xlabel(f"alpha (P2, h = {H_ALPHA * 1e3:g} mm)")
    for ax in axes[:, c]:
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
axes[0, 0].legend()
fig.tight_layout()
fig.savefig(OUT / "crush_convergence.png", dpi=110)
print(f"wrote {OUT / 'crush_convergence.csv'} and {OUT / 'crush_convergence.png'}")

# %% [markdown]
# ## Checks
# Every run finished and closed its energy balance within 1 % of the work; every case has all its seeds.

# %%
assert len(ok) == len(rows), [r for r in rows if r["status"] != "ok"]
assert all(abs(r["energy_residual_max"]) < 1e-2 for r in ok)
assert all(c["seeds"] == len(SEEDS) and c["peak_force_N_min"] <= c["peak_force_N_mean"] <= c["peak_force_N_max"] for c in case_rows)
print("checks passed")
