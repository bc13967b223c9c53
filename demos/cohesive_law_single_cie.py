# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # The cohesive law on a single interface element (paper Sect. 2.3, Eq. 2-12, Fig. 2)
#
# A cohesive interface element (CIE) joins two faces of neighbouring tets. Here it is alone: one
# linear CIE on a triangle of area A = 0.5 m^2 (its two faces coincide at the start), and we
# prescribe the separation of face B from face A and read the traction the CIE puts back:
#
# - mode I: face B pulled along the normal; the traction rises linearly (penalty k_n, Eq. 4)
#   to the tensile strength f_t, then softens to zero; the area under the curve is G_IC;
# - mode II: face B slid in the plane; the peak is the cohesion c, the area G_IIC;
# - mixed mode: both at once; the peak and the critical energy follow the mixed-mode criterion
#   (Eq. 9, the power law with exponent beta).
#
# The CIE is the same C++ element the simulations use (`fdem._kernels.cohesive.Elements`,
# built by `fdem.physics.cohesive.build_cohesive`), so every number here is the code's own.
# Checks at the end: the dissipated energy equals G_C A in modes I and II.
# Runtime: a few seconds (`FDEM_DEMO_QUICK=1`: fewer increments, the same checks).

# %%
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fdem.physics.bulk import MATERIAL
from fdem.physics.cohesive import COHESIVE, build_cohesive

QUICK = os.environ.get("FDEM_DEMO_QUICK") == "1"
OUT = Path(os.environ.get("FDEM_DEMO_OUT", "results/demos"))
OUT.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## One CIE
# The material and the CIE parameters are the defaults of `docs/parameters.md`, without the
# strength scatter (ft_cov = 0: the CIE gets exactly the mean strength). l_e = 10 mm.

# %%
material = MATERIAL.defaults()
params = {**COHESIVE.defaults(), "enabled": True, "ft_cov": 0.0}
tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
X = np.vstack([tri, tri])                      # nodes 0-2: face A, nodes 3-5: face B
nodes = np.array([[[0, 1, 2], [3, 4, 5]]])
A = 0.5
normal = np.array([0.0, 0.0, 1.0])


def fresh():
    return build_cohesive(X, nodes, np.array([[0, 1]]), material, params, seed=0, l_e=0.01)


cie = fresh()
ft, c = float(cie.ft[0]), float(cie.c[0])
print(f"k_n = {cie.kn:.3e} Pa/m, k_s = {cie.ks:.3e} Pa/m, f_t = {ft / 1e6:.2f} MPa, c = {c / 1e6:.2f} MPa, "
      f"G_IC = {params['GIc']:g} J/m^2, G_IIC = {params['GIIc']:g} J/m^2")

# %% [markdown]
# ## Driving the separation
# Face B is moved by s(t) along a fixed direction; after each move the CIE updates its damage
# (the history is irreversible) and we record the traction on face B along that direction.
# Which way is "opening" depends on the orientation of the face: the first step tells.

# %%
def drive(direction, s_max, n):
    e = fresh()
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    s_peak_guess = min(ft / e.kn, c / e.ks)
    s = np.concatenate([np.linspace(0.0, 3 * s_peak_guess, n // 4, endpoint=False), np.linspace(3 * s_peak_guess, s_max, n)])
    traction = np.zeros_like(s)
    for i, si in enumerate(s):
        x = X.copy()
        x[3:] += si * d
        e.elements.update(x, float(i))
        f = e.elements.forces()
        traction[i] = f[3:].sum(axis=0) @ d / A  # internal force on face B (it resists the opening): positive while it holds
    return s, traction, e


n = 400 if QUICK else 4000
delta_I = 2 * params["GIc"] / ft          # where linear softening would end
delta_II = 2 * params["GIIc"] / c
s1, t1, e1 = drive(normal, 1.5 * delta_I, n)
if t1[1] < 0:                              # the face's normal points the other way
    normal = -normal
    s1, t1, e1 = drive(normal, 1.5 * delta_I, n)
s2, t2, e2 = drive([1.0, 0.0, 0.0], 1.5 * delta_II, n)
mix = normal + np.array([1.0, 0.0, 0.0])   # 45 degrees: equal normal and tangential opening
s3, t3, e3 = drive(mix, 1.5 * max(delta_I, delta_II), n)

# %% [markdown]
# ## Traction-separation curves (Fig. 2) and the dissipated energy

# %%
fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
for ax, (s, t, e, title) in zip(axes, ((s1, t1, e1, "mode I (normal opening)"), (s2, t2, e2, "mode II (sliding)"),
                                       (s3, t3, e3, "mixed mode (45 degrees)"))):
    ax.plot(1e6 * s, t / 1e6, "b-")
    ax.set_xlabel("separation along the loading direction [µm]")
    ax.set_ylabel("traction [MPa]")
    ax.set_title(f"{title}: dissipated {e.elements.fracture_dissipation() / A:.1f} J/m^2")
    ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(OUT / "cohesive_law_single_cie.png", dpi=110)
print(f"figure: {OUT / 'cohesive_law_single_cie.png'}")

G1 = e1.elements.fracture_dissipation() / A
G2 = e2.elements.fracture_dissipation() / A
G3 = e3.elements.fracture_dissipation() / A
work1 = np.trapz(t1, s1)
print(f"mode I:  peak {t1.max() / 1e6:.3f} MPa (f_t {ft / 1e6:.3f}), dissipated {G1:.3f} J/m^2 (G_IC {params['GIc']:g}), "
      f"area under the curve {work1:.3f} J/m^2, broken: {bool(e1.elements.broken[0])}")
print(f"mode II: peak {t2.max() / 1e6:.3f} MPa (c {c / 1e6:.3f}), dissipated {G2:.3f} J/m^2 (G_IIC {params['GIIc']:g}), "
      f"broken: {bool(e2.elements.broken[0])}")
print(f"mixed:   peak {t3.max() / 1e6:.3f} MPa, dissipated {G3:.3f} J/m^2, frozen G_C "
      f"{float(np.max(e3.elements.critical_energy)):.3f} J/m^2 (between G_IC and G_IIC)")

# %% [markdown]
# ## Checks
# The dissipated energy is G_C A in the pure modes (within 1 %), the peaks are f_t and c
# (within the increment). In mixed mode, with equal normal and tangential openings the energy
# release rates stand in the ratio G_I / G_II = k_n / k_s = r while the CIE is elastic, and the
# linear criterion of Eq. 9 (beta = 1), G_I / G_IC + G_II / G_IIC = 1, gives
# G_C = (1 + r) / (r / G_IC + 1 / G_IIC).

# %%
assert abs(G1 / params["GIc"] - 1) < 0.01, G1
assert abs(G2 / params["GIIc"] - 1) < 0.01, G2
assert abs(work1 / params["GIc"] - 1) < 0.02, work1
assert abs(t1.max() / ft - 1) < 0.02 and abs(t2.max() / c - 1) < 0.02
gc3 = float(np.max(e3.elements.critical_energy))
r = cie.kn / cie.ks
gc_eq9 = (1 + r) / (r / params["GIc"] + 1 / params["GIIc"])
print(f"mixed mode: G_C {gc3:.3f} J/m^2, Eq. 9 with beta = {params['beta']:g}: {gc_eq9:.3f} J/m^2")
assert params["beta"] != 1.0 or abs(gc3 / gc_eq9 - 1) < 1e-6
assert abs(G3 / gc3 - 1) < 0.01
assert e1.elements.broken[0] and e2.elements.broken[0] and e3.elements.broken[0]
print("checks passed")
