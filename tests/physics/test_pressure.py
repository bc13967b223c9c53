"""The follower pressure as a force term of a run: an elastic box under a confining pressure
receives the work -int p dV of its enclosed volume, the energy balance closes, and its
volumetric strain is that of its bulk modulus."""

import numpy as np
import pytest
from scipy.optimize import brentq

from fdem.geometry import meshing
from fdem.physics import bulk as model
from fdem.physics.pressure import PressureLoad, exterior_triangles
from fdem.run.driver import Run
from fdem.run.stages import Every, Stage

MAT = {"law": "neo-hookean", "E": 1e7, "nu": 0.25, "rho": 1000.0}


def test_a_pressurised_elastic_box_gets_the_work_of_its_volume_change_and_its_bulk_strain():
    pm = meshing.generate_box((0.02, 0.02, 0.02), 0.01, order=1)
    bm = model.build_bulk_model(pm, 1, MAT, broken=False)
    tri = exterior_triangles(bm, pm)
    p = 2e5  # 2 % of E: small strain
    load = PressureLoad(tri, bm.layout.X, p, ramp=4e-3)
    run = Run(bm, [load], time={"dt": 0.0, "safety": 0.8}, damping={"mass": 600.0}, threads=1)
    V0 = load.volume(run.solver.x)
    assert V0 == pytest.approx(0.02 ** 3, rel=1e-12)
    volumes, pressures = [V0], [0.0]

    def track(r):
        volumes.append(load.volume(r.solver.x))
        pressures.append(load.kernel.pressure(r.solver.time))  # p at the time of x_n

    run.execute([Stage("load", duration=1.5e-2)], [Every(1, track, at_end=False)], progress=False)
    V, P = np.array(volumes), np.array(pressures)
    W_volume = -np.sum(0.5 * (P[1:] + P[:-1]) * np.diff(V))  # -int p dV, trapezoidal in time
    e = run.solver.energies()
    W_p = e["terms"]["pressure"]["work"]
    # a free body under a uniform pressure deforms homogeneously: x = J^(1/3) X, and the
    # neo-Hookean Cauchy stress of that state, (mu (J^(2/3) - 1) + lambda ln J) / J, equals -p
    mu, lam = model.lame(MAT["E"], MAT["nu"])
    J = brentq(lambda J: (mu * (J ** (2 / 3) - 1) + lam * np.log(J)) / J + p, 0.5, 1.0)
    J_fe = V[-1] / V0
    residual = (e["W"] + e["E0"] - e["Es"] - e["Ek"] - e["Edamp"]) / e["W"]
    print(f"[ measured ] pressurised box: W_p / (-int p dV) - 1 = {W_p / W_volume - 1:.1e}, J = {J_fe:.6f} (exact "
          f"{J:.6f}), balance residual {residual:.1e}, E_k/W = {e['Ek'] / e['W']:.1e}")
    assert e["W"] == W_p  # the pressure is the only load
    assert W_p == pytest.approx(W_volume, rel=3e-6)  # the trapezoid in time: O(dt^2), 1.2e-6 measured
    assert abs(residual) < 1e-3
    assert (1 - J_fe) == pytest.approx(1 - J, rel=1e-3)
