# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # Crushing a sphere between two platens (paper Sect. 3, Fig. 3)
#
# The paper's single-particle crushing test with the Python API: a breakable sphere (a
# cohesive element on every interior facet of its tet mesh) between two rigid platens, the top
# one moving down. We set it up, run it, and look at the force-displacement curve, the fragments
# and the energy balance (Eq. 17). `docs/crushing.md` has the full-size numbers.
# Runtime: about 1 minute on 2 cores (`FDEM_DEMO_QUICK=1`: a 20 mm mesh, ~10 s).

# %%
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fdem import config
from fdem.analysis.triaxial import read_history
from fdem.experiments.crushing import CRUSH, CrushRun

QUICK = os.environ.get("FDEM_DEMO_QUICK") == "1"
OUT = Path(os.environ.get("FDEM_DEMO_OUT", "results/demos")) / "crushing_a_sphere"

# %% [markdown]
# ## Set-up
# Every parameter has a default (`docs/parameters.md`); `--set`-style strings override them.
# The defaults: a 60 mm sphere meshed with 10-node tets at h = 10 mm, granite-like bulk
# (E = 40 GPa), CIEs with lognormal tensile strengths (mean 6 MPa, CoV 0.2), the top platen at
# 0.5 m/s after a smooth start.

# %%
sets = ["output.field_interval=-1.0", "output.progress=false"] + (["mesh.h=0.02"] if QUICK else [])
cfg = config.load(CRUSH, None, sets, seed=0)
run = CrushRun(cfg)
print(run.describe())

# %% [markdown]
# ## Run
# The explicit loop runs in C++; the run stops after the particle has failed (the force fell
# below 30 % of its peak) and a little more travel. The run folder holds the history, the
# summary and the figures.

# %%
summary = run.run(OUT, progress=False)
print(f"peak force {summary['peak_force_N'] / 1e3:.2f} kN at {summary['disp_at_peak_m'] * 1e3:.3f} mm of travel; "
      f"{summary['n_broken']} of {summary['n_cie']} CIEs broken; {summary['n_major_fragments']} fragments of >= 5 % "
      f"of the volume; energy residual {summary['energy_residual']:.1e}")

# %% [markdown]
# ## Force-displacement and energies
# W, the work of the platens, goes into strain energy E_s, kinetic energy E_k, fracture E_d,
# friction E_f and damping: their balance (Eq. 17) closes to the residual printed above.

# %%
h = read_history(OUT / "history.csv")
fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
axes[0].plot(1e3 * h["platen_disp_m"], h["force_N"] / 1e3)
axes[0].set_xlabel("platen travel [mm]")
axes[0].set_ylabel("top platen force [kN]")
axes[0].set_title("force-displacement (Fig. 3a)")
for key, label in (("W_J", "W"), ("Es_J", "E_s"), ("Ek_J", "E_k"), ("Ed_J", "E_d"), ("Ef_J", "E_f"), ("Edamp_J", "damping")):
    axes[1].plot(1e3 * h["platen_disp_m"], h[key], label=label)
axes[1].set_xlabel("platen travel [mm]")
axes[1].set_ylabel("energy [J]")
axes[1].legend()
axes[1].set_title("energy balance (Eq. 17)")
for ax in axes:
    ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(OUT / "demo_curves.png", dpi=110)
print(f"figures: {OUT}/demo_curves.png, {OUT}/fracture_sequence_exploded.png")

# %% [markdown]
# ## Checks
# The energy balance closes within 1 % of the work, the particle failed, and the largest
# fragments are the pieces the summary lists (their volume fractions add up to 1).

# %%
assert summary["failed"], "the particle did not fail"
assert abs(summary["energy_residual_max"]) < 1e-2
frac = np.asarray(summary["fragment_volume_fractions"])
assert abs(frac.sum() - 1) < 1e-9 and summary["n_major_fragments"] >= 2
residual = (h["W_J"] - h["Es_J"] - h["Ek_J"] - h["Ed_J"] - h["Ef_J"] - h["Edamp_J"]) / np.maximum(np.abs(h["W_J"]), 1e-300)
assert abs(residual[-1] - summary["energy_residual"]) < 1e-6
print("checks passed")
