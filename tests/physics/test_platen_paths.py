"""Platen paths (fdem.physics.platens): the smooth start of platen_path and the phased speeds of
phased_path (the triaxial test's slow start): displacements exact at the table's nodes against
the integral of the speed, the speed continuous, the final velocity."""
import math

import numpy as np
import pytest

from fdem.physics.platens import phased_path, phased_speed, platen_path

PHASES = [(2e-4, 0.1, 5e-4), (1e-4, 1.5, math.inf)]  # (ramp [s], speed [m/s], hold [s])


def speed_integral(phases, t, n=200_001):
    tau = np.linspace(0.0, t, n)
    v = np.array([phased_speed(phases, x) for x in tau])
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(tau)))  # trapezoids


def test_phased_path_is_the_integral_of_its_speed_at_every_node():
    d = np.array([0.0, 0.0, -1.0])
    t, u, v_after = phased_path(d, PHASES)
    assert np.all(np.diff(t) > 0) and t[0] == 0.0 and u[0] == pytest.approx(np.zeros(3))
    assert np.array_equal(v_after, 1.5 * d)
    for k in (8, 32, 33, 34, 50, len(t) - 1):  # in the first ramp, at its end, the hold, the second ramp
        assert -u[k, 2] == pytest.approx(speed_integral(PHASES, t[k]), rel=1e-8, abs=1e-15)
    # the first ramp covers half of its length at the start speed; the hold the rest at that speed
    assert -u[32, 2] == pytest.approx(0.5 * 0.1 * 2e-4, rel=1e-12)
    assert -u[33, 2] == pytest.approx(0.5 * 0.1 * 2e-4 + 0.1 * 5e-4, rel=1e-12)
    assert t[-1] == pytest.approx(2e-4 + 5e-4 + 1e-4, rel=1e-12)


def test_phased_speed_is_continuous_and_ends_at_the_last_speed():
    taus = np.linspace(0.0, 1.2e-3, 24_001)
    v = np.array([phased_speed(PHASES, x) for x in taus])
    assert v[0] == 0.0 and v[-1] == 1.5
    assert np.max(np.abs(np.diff(v))) < 1.5 * math.pi / 2 / 1e-4 * (taus[1] - taus[0]) * 1.001  # the steepest ramp
    assert phased_speed(PHASES, 4e-4) == 0.1 and phased_speed(PHASES, 7.5e-4) == pytest.approx(0.8)


def test_one_phase_equals_the_smooth_start_of_platen_path():
    d = np.array([0.0, 0.0, -1.0])
    t1, u1, v1 = platen_path(1.5 * d, 1e-4, math.inf)
    t2, u2, v2 = phased_path(d, [(1e-4, 1.5, math.inf)])
    assert np.allclose(t1, t2, rtol=0, atol=1e-18) and np.allclose(u1, u2, rtol=1e-14, atol=1e-20)
    assert np.array_equal(v1, v2)
