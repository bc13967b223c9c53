"""Shared by the tests: the dense linearised system of small models, K by central differences of
the real kernels' forces (the bulk's internal force, plus the CIE forces of a fresh copy of their
state), and its largest eigenvalue omega_max^2 against the lumped masses."""

import numpy as np


def stiffness(bm, cm=None, eps: float = 1e-10) -> np.ndarray:
    """K (3n x 3n, symmetrised) at the reference positions of the BulkModel bm, with the CIE
    springs of the CohesiveModel cm if given."""
    X = bm.layout.X.ravel()
    n = X.size
    K = np.zeros((n, n))
    for j in range(n):
        d = np.zeros(n)
        d[j] = eps
        cols = []
        for sgn in (1, -1):
            x = (X + sgn * d).reshape(-1, 3)
            f = bm.bulk.internal_force(x).ravel()
            if cm is not None:
                e = cm.elements.copy()
                e.update(x, 0.0)
                f = f + e.forces().ravel()
            cols.append(f)
        K[:, j] = (cols[0] - cols[1]) / (2 * eps)
    return 0.5 * (K + K.T)


def largest_eigenvalue(K: np.ndarray, mass: np.ndarray) -> float:
    """The largest eigenvalue of M^-1 K (M = diag of the nodal masses, 3 per node) [1/s^2]."""
    s = 1 / np.sqrt(np.repeat(mass, 3))
    return float(np.linalg.eigvalsh(s[:, None] * K * s[None, :]).max())
