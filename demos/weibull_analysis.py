# ---
# jupyter:
#   jupytext:
#     text_representation:
#       format_name: percent
# ---

# %% [markdown]
# # The Weibull analysis of grain strengths (paper Sect. 3, Eq. 13-16, Fig. 4)
#
# A crushing campaign (`fdem weibull`) gives one strength per grain, the characteristic stress
# sigma = F / d^2 (Eq. 13) from the peak force F and the platen distance d at the peak. Weibull
# statistics say the survival probability of a grain at stress sigma is
#
#     P_s(sigma) = exp(-(sigma / sigma_0)^m)                                   (Eq. 15)
#
# so ln ln(1/P_s) = m ln sigma - m ln sigma_0 is a straight line (Eq. 16): its slope is the
# Weibull modulus m (the larger, the less scatter), and sigma_0 the stress at P_s = 37 %. With
# the strengths sorted, the i-th of n gets P_s = 1 - i/(n + 1) (mean rank). This demo fits that
# line to samples of known m and sigma_0, shows how far n = 30 grains pin m down, and, given a
# campaign folder (`FDEM_WEIBULL_DIR` = the --out of `fdem weibull`), fits its strengths too.
# Runtime: seconds.

# %%
import csv
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from fdem.analysis import weibull

QUICK = os.environ.get("FDEM_DEMO_QUICK") == "1"
OUT = Path(os.environ.get("FDEM_DEMO_OUT", "results/demos"))
OUT.mkdir(parents=True, exist_ok=True)
rng = np.random.default_rng(7)

# %% [markdown]
# ## A sample of known modulus
# Weibull draws: sigma = sigma_0 (-ln U)^(1/m), U uniform. m = 5 is typical of rock grains,
# sigma_0 = 5 MPa.

# %%
m_true, s0_true = 5.0, 5e6
n = 30
sample = s0_true * (-np.log(rng.uniform(size=n))) ** (1 / m_true)
f = weibull.fit(sample)
print(f"n = {n}: m = {f.m:.2f} (true {m_true}), sigma_0 = {f.sigma0_Pa / 1e6:.3f} MPa (true {s0_true / 1e6}), "
      f"r^2 = {f.r2:.3f}, KS D = {f.ks_D:.3f}, p = {f.ks_p:.2f}")

# %% [markdown]
# ## How well do 30 grains determine m?
# Repeat the experiment many times: the fitted m scatters, and the mean-rank least squares of
# Eq. 16 is biased low for small n (the paper asks for at least 30 grains).

# %%
trials = 200 if QUICK else 2000
ms = np.array([weibull.fit(s0_true * (-np.log(rng.uniform(size=n))) ** (1 / m_true)).m for _ in range(trials)])
print(f"{trials} samples of {n}: m median {np.median(ms):.2f}, 10-90 % {np.percentile(ms, 10):.2f}-{np.percentile(ms, 90):.2f}")
big = s0_true * (-np.log(rng.uniform(size=3000))) ** (1 / m_true)
fb = weibull.fit(big)
print(f"one sample of 3000: m = {fb.m:.3f}, sigma_0 = {fb.sigma0_Pa / 1e6:.4f} MPa")

# %% [markdown]
# ## The Weibull plot (Fig. 4), and a campaign's strengths if given

# %%
sets = [("synthetic, m = 5", sample)]
camp = os.environ.get("FDEM_WEIBULL_DIR")
if camp:
    with open(Path(camp) / "strengths.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["failed"] == "True"]
    sets.append((f"campaign {camp}", np.array([float(r["sigma_Pa"]) for r in rows])))
fig, ax = plt.subplots(figsize=(7, 5))
for k, (label, s) in enumerate(sets):
    s = np.sort(s)
    fk = weibull.fit(s)
    y = np.log(np.log(1 / weibull.survival_mean_rank(len(s))))
    ax.plot(s / 1e6, y, "o", color=f"C{k}", ms=4)
    x = np.geomspace(s[0], s[-1], 50)
    ax.plot(x / 1e6, fk.m * np.log(x / fk.sigma0_Pa), "-", color=f"C{k}",
            label=f"{label}: m = {fk.m:.2f}, $\\sigma_0$ = {fk.sigma0_Pa / 1e6:.3g} MPa, KS p = {fk.ks_p:.2f}")
ax.set_xscale("log")
ax.set_xlabel(r"$\sigma = F/d^2$ [MPa] (log scale)")
ax.set_ylabel(r"$\ln\ln(1/P_s)$")
ax.grid(alpha=0.3, which="both")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(OUT / "weibull_analysis.png", dpi=110)
print(f"figure: {OUT / 'weibull_analysis.png'}")

# %% [markdown]
# ## Checks
# A large sample recovers m and sigma_0 within 5 % and 1 %; the 30-grain fits centre within
# 15 % of the true m; the KS test does not reject the true distribution.

# %%
assert abs(fb.m / m_true - 1) < 0.05 and abs(fb.sigma0_Pa / s0_true - 1) < 0.01
assert abs(np.median(ms) / m_true - 1) < 0.15
assert fb.ks_p > 0.01
print("checks passed")
