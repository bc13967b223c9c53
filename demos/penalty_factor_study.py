# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Penalty factor study: effective modulus of a body full of cohesive interfaces
#
# Cohesive interface elements (CIEs) sit on every interior facet of a breakable particle, so
# even before any damage they make the body more compliant. The paper (Ma et al. 2016,
# Sect. 2.3) sets the penalty stiffness from the bulk modulus and the element size,
# k_n = alpha E / l_e (Eq. 4), k_s = alpha G / l_e (Eq. 5), and estimates the effective modulus
# of solid layers of thickness l_e joined by interfaces by Eq. (3):
#
#     E_eff = E / (1 + E / (k_n l_e)) = E / (1 + 1/alpha).
#
# This study compresses specimens quasi-statically (fdem.effective_modulus: dynamic relaxation
# with the explicit solver) and measures E_eff:
# 1. against alpha, on a layered column (CIEs only on planes l_e apart: Eq. 3's own set-up) and
#    on an unstructured cube with a CIE on every interior facet (P1 and P2 tets);
# 2. against the mesh size h, with alpha fixed (Eq. 4: k_n grows as the mesh is refined) and
#    with k_n fixed (the penalty chosen once, for one mesh).
#
# On the unstructured mesh E_eff/E follows 1/(1 + c/alpha) with one constant c; Eq. (3) is
# c = 1. Outputs: `penalty_factor_study.csv` and `penalty_factor_study.png` in OUT.
# Runtime: about 2 minutes on 2 cores (`FDEM_DEMO_QUICK=1`: fewer cases, P1 only, ~20 s).

# %%
import csv
import os
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy.optimize import minimize_scalar

from fdem.physics.cohesive import COHESIVE
from fdem.experiments import effective_modulus
from fdem.geometry import meshing
from fdem.physics import bulk as model

QUICK = os.environ.get("FDEM_DEMO_QUICK") == "1"
OUT = Path(os.environ.get("FDEM_DEMO_OUT", "results")) / "penalty_factor_study"
OUT.mkdir(parents=True, exist_ok=True)
MAT = {"law": "neo-hookean", "E": 40e9, "nu": 0.2, "rho": 2700.0}
COH = {**COHESIVE.defaults(), "enabled": True, "ft_cov": 0.0}   # compression only: no damage
L = 0.05                                                     # cube edge [m]
ALPHAS = [5.0, 50.0, 200.0] if QUICK else [2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0]
ORDERS = (1,) if QUICK else (1, 2)
rows = []
t_start = time.perf_counter()


def record(study, specimen, order, h, alpha, kn, l_e, E_eff, n_cells, n_cie):
    rows.append({"study": study, "specimen": specimen, "order": order, "h_m": h, "alpha": alpha,
                 "kn_Pa_per_m": kn, "l_e_m": l_e, "E_eff_over_E": E_eff / MAT["E"],
                 "eq3_over_E": 1.0 / (1.0 + MAT["E"] / (kn * l_e)), "n_cells": n_cells, "n_cie": n_cie})
    print(f"{study:12s} {specimen:7s} P{order} h = {h * 1e3:5.2f} mm alpha = {alpha:6.1f}: "
          f"E_eff/E = {E_eff / MAT['E']:.4f} (Eq. 3: {rows[-1]['eq3_over_E']:.4f})", flush=True)


# %% [markdown]
# ## 1. Layered column: Eq. (3)'s own set-up
# A column of 8 layers, each one element thick (continuous inside), CIEs only on the 7 planes
# between layers; the strain is measured from interface to interface.

# %%
le, N = 0.01, 8
column_pm, planes = effective_modulus.layered_box([le, le, N * le], [1, 1, N])
plane_nodes = effective_modulus.plane_nodes

for alpha in ALPHAS:
    bm, cm = model.build_breakable_model(column_pm, 1, MAT, {**COH, "alpha": alpha, "l_e": le}, keep=planes)
    r = effective_modulus.compress(bm, cm, gauge=(plane_nodes(bm, le), plane_nodes(bm, (N - 1) * le)))
    record("alpha", "column", 1, le, alpha, cm.kn, cm.l_e, r.E_gauge, bm.n_cells, cm.n_cie)

# %% [markdown]
# ## 2. Unstructured cube, a CIE on every interior facet, against alpha

# %%
cube = meshing.generate_box([L, L, L], 0.01, order=1)
for order in ORDERS:
    for alpha in ALPHAS:
        bm, cm = model.build_breakable_model(cube, order, MAT, {**COH, "alpha": alpha})
        r = effective_modulus.compress(bm, cm)
        record("alpha", "cube", order, 0.01, alpha, cm.kn, cm.l_e, r.E_eff, bm.n_cells, cm.n_cie)

# %% [markdown]
# ## 3. Against the mesh size: alpha fixed (Eq. 4) and k_n fixed

# %%
ALPHA = 50.0
kn_fixed = None
for h in ((0.0167, 0.01) if QUICK else (0.0167, 0.0125, 0.01, 0.0083, 0.00625)):
    pm = meshing.generate_box([L, L, L], h, order=1)
    bm, cm = model.build_breakable_model(pm, 1, MAT, {**COH, "alpha": ALPHA})
    r = effective_modulus.compress(bm, cm)
    record("mesh-alpha", "cube", 1, h, ALPHA, cm.kn, cm.l_e, r.E_eff, bm.n_cells, cm.n_cie)
    if kn_fixed is None:                         # the penalty of the coarsest mesh, kept
        kn_fixed, le_fixed = cm.kn, cm.l_e
    alpha_equiv = kn_fixed * cm.l_e / MAT["E"]   # the same k_n expressed as alpha on this mesh
    bm, cm = model.build_breakable_model(pm, 1, MAT, {**COH, "alpha": alpha_equiv})
    r = effective_modulus.compress(bm, cm)
    record("mesh-kn", "cube", 1, h, alpha_equiv, cm.kn, cm.l_e, r.E_eff, bm.n_cells, cm.n_cie)

# %% [markdown]
# ## Fit of 1/(1 + c/alpha) and the CSV

# %%
fits = {}
for order in ORDERS:
    sel = [r for r in rows if r["study"] == "alpha" and r["specimen"] == "cube" and r["order"] == order]
    a = np.array([r["alpha"] for r in sel])
    y = np.array([r["E_eff_over_E"] for r in sel])
    c = minimize_scalar(lambda c: np.sum((1 / (1 + c / a) / y - 1) ** 2), bounds=(0.01, 100), method="bounded").x
    fits[order] = (c, np.abs(1 / (1 + c / a) / y - 1).max())
    print(f"cube P{order}: E_eff/E = 1/(1 + c/alpha) with c = {c:.3f} (Eq. 3: c = 1), worst point "
          f"{100 * fits[order][1]:.2f} %")
with open(OUT / "penalty_factor_study.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)

# %% [markdown]
# ## Plots

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))
aa = np.geomspace(1.5, 300, 200)
ax1.semilogx(aa, 1 / (1 + 1 / aa), "k-", label="Eq. (3): 1/(1 + 1/alpha)")
for order, style in ((1, "C0"), (2, "C1"))[:len(ORDERS)]:
    c, worst = fits[order]
    ax1.semilogx(aa, 1 / (1 + c / aa), "--", color=style, label=f"fit 1/(1 + {c:.2f}/alpha), P{order}")
    sel = [r for r in rows if r["study"] == "alpha" and r["specimen"] == "cube" and r["order"] == order]
    ax1.semilogx([r["alpha"] for r in sel], [r["E_eff_over_E"] for r in sel], "o", color=style,
                 label=f"unstructured cube, P{order}")
sel = [r for r in rows if r["study"] == "alpha" and r["specimen"] == "column"]
ax1.semilogx([r["alpha"] for r in sel], [r["E_eff_over_E"] for r in sel], "ks", mfc="none", ms=9,
             label="layered column (CIEs l_e apart)")
ax1.set_xlabel("penalty factor alpha (k_n = alpha E / l_e)")
ax1.set_ylabel("E_eff / E")
ax1.set_title("Effective modulus against alpha")
ax1.grid(True, which="both", alpha=0.3)
ax1.legend(fontsize=8)
for study, style, label in (("mesh-alpha", "C0o-", f"alpha = {ALPHA:g} fixed (Eq. 4)"),
                            ("mesh-kn", "C3s-", "k_n fixed (that of the coarsest mesh)")):
    sel = [r for r in rows if r["study"] == study]
    ax2.plot([r["l_e_m"] * 1e3 for r in sel], [r["E_eff_over_E"] for r in sel], style, label=f"cube P1, {label}")
    ax2.plot([r["l_e_m"] * 1e3 for r in sel], [r["eq3_over_E"] for r in sel], style[:2] + ":",
             label=f"Eq. (3), {label}")
ax2.set_xlabel("mean element size l_e [mm]")
ax2.set_ylabel("E_eff / E")
ax2.set_title("Effective modulus against mesh size")
ax2.grid(True, alpha=0.3)
ax2.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "penalty_factor_study.png", dpi=120)
print(f"wrote {OUT / 'penalty_factor_study.csv'} and {OUT / 'penalty_factor_study.png'} "
      f"in {time.perf_counter() - t_start:.0f} s")

# %% [markdown]
# ## Checks
# The layered column is Eq. (3)'s own set-up: its modulus follows Eq. (3) within 1 %; on the
# unstructured cube the modulus grows with alpha toward E, and the one-constant law fits every
# point within 3 %.

# %%
for r in (r for r in rows if r["specimen"] == "column"):
    assert abs(r["E_eff_over_E"] / r["eq3_over_E"] - 1) < 0.01, r
for order in ORDERS:
    y = [r["E_eff_over_E"] for r in rows if r["study"] == "alpha" and r["specimen"] == "cube" and r["order"] == order]
    assert all(b > a for a, b in zip(y, y[1:])) and y[-1] < 1.0
    assert fits[order][1] < 0.03, fits[order]
print("checks passed")
