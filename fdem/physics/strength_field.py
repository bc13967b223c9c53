"""Spatially correlated CIE strengths: a lognormal random field (cohesive.correlation_length).

Real grains have flaws: weak zones larger than one element, so that neighbouring facets are
weak together. Independent draws per CIE (the default) average that away: a crack must cut
many CIEs, and the grain's strength scatters far less than the CIEs' (docs/crushing.md). Here
the log-strength is a stationary Gaussian field with the squared-exponential correlation

    corr(ln f_t(x), ln f_t(y)) = exp(-|x - y|^2 / (2 l^2)),

l the correlation length, sampled by random Fourier features (the spectral method: a sum of
N_MODES cosines with wave vectors drawn from the field's spectral density, N(0, I / l^2), and
uniform phases; Gaussian in the limit of many modes). f_t = exp(mu + s Z), s^2 = ln(1 + v^2),
mu = ln m - s^2/2: the lognormal of mean m and coefficient of variation v at every point, as
the independent draws. Seeded (numpy's PCG64), so the same seed gives the same field; the field
is evaluated at each CIE's centroid, so it does not depend on the CIE numbering.
"""

from __future__ import annotations

import math

import numpy as np

from fdem.errors import ConfigError

N_MODES = 1024  # cosines in the sum: the one-point distribution is Gaussian to ~1/sqrt(N_MODES)


def gaussian_field(points: np.ndarray, length: float, seed: int, n_modes: int = N_MODES) -> np.ndarray:
    """Z at the points (n, 3) [m]: zero mean, unit variance, correlation exp(-r^2 / (2 length^2))."""
    if not (math.isfinite(length) and length > 0):
        raise ConfigError(f"cohesive.correlation_length must be positive, got {length}")
    x = np.asarray(points, dtype=float).reshape(-1, 3)
    rng = np.random.Generator(np.random.PCG64(seed))
    omega = rng.normal(size=(n_modes, 3)) / length
    phase = rng.uniform(0.0, 2.0 * math.pi, size=n_modes)
    z = np.zeros(len(x))
    for start in range(0, n_modes, 128):  # blocks: memory n x 128
        w, p = omega[start:start + 128], phase[start:start + 128]
        z += np.cos(x @ w.T + p).sum(axis=1)
    return math.sqrt(2.0 / n_modes) * z


def lognormal_field(points: np.ndarray, mean: float, cov: float, length: float, seed: int) -> np.ndarray:
    """Strengths [Pa] at the points: lognormal of the given mean and CoV at every point, log
    correlated over `length` (module docstring)."""
    s2 = math.log1p(cov * cov)
    return np.exp(math.log(mean) - 0.5 * s2 + math.sqrt(s2) * gaussian_field(points, length, seed))
