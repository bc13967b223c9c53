"""Where the breakage of a triaxial test lies: in the shear band or outside it (beyond the paper:
its Sect. 5.1 says breakage concentrates in the shear band, from pictures).

The band is taken as the grains that moved least like the sample as a whole: fit one affine map
x1 = F x0 + c to the grains' centroids between two states (least squares, weighted by the
grains' volumes), and rank the grains by their non-affine displacement |x1 - (F x0 + c)| (the
DEM measure of local rearrangement; in a sample that deforms homogeneously it is ~0). The
band is the grains of the largest non-affine displacement that hold `share` of the volume
(default a quarter). Breakage in the band is then compared with that share: a broken-CIE
fraction in the band well above `share` means the breakage concentrates there.

    r = non_affine_displacement(c0, c1, volumes)
    band = band_grains(r, volumes, share=0.25)
    out = breakage_in_band(broken_per_grain, band, volumes)
"""

from __future__ import annotations

import numpy as np

from fdem.errors import ConfigError

BAND_SHARE = 0.25


def non_affine_displacement(x0, x1, weights=None) -> np.ndarray:
    """|x1 - (F x0 + c)| per point for the weighted least-squares affine map (F, c) [m]."""
    x0, x1 = np.asarray(x0, dtype=float), np.asarray(x1, dtype=float)
    if x0.shape != x1.shape or x0.ndim != 2 or x0.shape[1] != 3 or len(x0) < 4:
        raise ConfigError("non_affine_displacement needs two (n, 3) arrays of the same points, n >= 4")
    w = np.ones(len(x0)) if weights is None else np.asarray(weights, dtype=float)
    A = np.hstack([x0, np.ones((len(x0), 1))])
    sw = np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(A * sw, x1 * sw, rcond=None)
    return np.linalg.norm(x1 - A @ coef, axis=1)


def band_grains(residual, volumes, share: float = BAND_SHARE) -> np.ndarray:
    """bool per grain: the grains of the largest residual holding `share` of the total volume."""
    r, v = np.asarray(residual, dtype=float), np.asarray(volumes, dtype=float)
    if not 0 < share < 1:
        raise ConfigError(f"the band's share of the volume must lie in (0, 1), got {share}")
    order = np.argsort(-r, kind="stable")
    cum = np.cumsum(v[order]) / v.sum()
    band = np.zeros(len(r), dtype=bool)
    band[order[: int(np.searchsorted(cum, share) + 1)]] = True
    return band


def breakage_in_band(broken_per_grain, band, volumes) -> dict:
    """The band's share of the volume and of the broken CIEs, and their ratio (> 1: the breakage
    concentrates in the band)."""
    b = np.asarray(broken_per_grain, dtype=float)
    v = np.asarray(volumes, dtype=float)
    vol_share = float(v[band].sum() / v.sum())
    total = float(b.sum())
    brk_share = float(b[band].sum() / total) if total > 0 else float("nan")
    return {"band_volume_fraction": vol_share, "band_grains": int(band.sum()), "broken_cie_in_band_fraction": brk_share,
            "concentration": brk_share / vol_share if total > 0 else float("nan"), "broken_cie": int(total)}
