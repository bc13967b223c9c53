"""The assembled estimate of the stable time step (fdem.run.time_step, C++ solver/stable_step.hpp):
Lanczos on M^-1 K against dense eigen-solves of small systems (P1, P2, with CIEs, with the
contact face springs), its gain over the sum of bounds, the contact model as a bound of real
contact stiffness, and runs at the chosen step that stay stable."""

import math

import dense_system
import numpy as np
import pytest

from fdem import _kernels
from fdem.geometry import meshing
from fdem.physics import bulk as model
from fdem.physics import contact
from fdem.physics.cohesive import COHESIVE
from fdem.physics.contact import CONTACT
from fdem.run import time_step

MAT = {"law": "neo-hookean", "E": 40e9, "nu": 0.2, "rho": 2700.0}  # the default grain
COH = {**COHESIVE.defaults(), "enabled": True, "ft_cov": 0.0}
CON = {**CONTACT.defaults(), "enabled": True, "eps_p": 40e9,
       "friction": {"particle_particle": 0.0, "particle_platen": 0.0, "broken_interface": 0.0}}


def dense_operator(term, n_nodes):
    """The columns of a term's stiffness model (ForceTerm.stiffness_action)."""
    n = 3 * n_nodes
    K = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        K[:, j] = term.stiffness_action(e.reshape(-1, 3)).ravel()
    return K


def two_boxes(order, h=0.01):
    return meshing.generate_boxes([((0, 0, 0), (0.02, 0.02, 0.02)), ((0.022, 0.003, 0.001), (0.02, 0.02, 0.02))], h, order=order)


CASES = ["P1 bulk", "P2 bulk", "P1 CIEs", "P2 CIEs", "P1 contact", "P2 contact", "P1 CIEs + contact"]


def build(case):
    order = 2 if case.startswith("P2") else 1
    with_cie, with_contact = "CIEs" in case, "contact" in case
    pm = two_boxes(order, h=0.02 if order == 2 else 0.01)
    if with_cie:
        bm, cm = model.build_breakable_model(pm, order, MAT, COH)
    else:
        bm, cm = model.build_bulk_model(pm, order, MAT, broken=False), None
    con = contact.build_contact(bm, pm, CON, {}, cm) if with_contact else None
    return bm, cm, con


@pytest.mark.parametrize("case", CASES)
def test_assembled_estimate_is_above_the_dense_largest_eigenvalue_and_within_10_percent(case):
    bm, cm, con = build(case)
    terms = [t for t in (cm, con) if t is not None]
    solver = model.make_solver(bm, 0.0, *([cm, con] if cm or con else []))
    est = time_step.estimate(bm, terms, solver, "assembled")
    K = dense_system.stiffness(bm, cm)
    if con is not None:
        K = K + dense_operator(con.driver, bm.layout.n_nodes)
    exact = dense_system.largest_eigenvalue(K, bm.mass)
    print(f"[ measured ] {case}: {bm.n_cells} tets, {3 * bm.layout.n_nodes} dofs: estimate / dense = {est.omega2 / exact:.4f}, "
          f"bounds / dense = {est.omega2_bounds / exact:.3f}, {est.iterations} Lanczos steps")
    assert est.converged
    assert exact <= est.omega2 <= 1.1 * exact
    assert est.omega2 <= est.omega2_bounds * (1 + 1e-12)


def test_the_estimate_gains_over_the_bounds_where_the_largest_terms_peak_apart():
    bm, cm, con = build("P1 CIEs + contact")
    solver = model.make_solver(bm, 0.0, cm, con)
    est = time_step.estimate(bm, [cm, con], solver, "assembled")
    bounds = time_step.estimate(bm, [cm, con], solver, "bounds")
    assert bounds.omega2 == pytest.approx(bm.omega2() + cm.omega2(bm.mass) + con.omega2(bm.mass), rel=1e-14)
    print(f"[ measured ] P1 CIEs + contact: dt assembled / dt bounds = {math.sqrt(bounds.omega2 / est.omega2):.3f}")
    assert est.omega2 < 0.85 * bounds.omega2


def test_the_contact_model_bounds_the_stiffness_of_a_real_face_contact():
    """Two cubes pressed face to face to a small depth: the tangent of the real contact forces
    (central differences of the driver's forces, frozen contact set) is below the grounded face
    springs of the model in the Loewner order, relative to the masses: the largest eigenvalue of
    M^-1/2 (K_model - K_real) M^-1/2's negative part is tiny against the model's."""
    pm = meshing.generate_boxes([((0, 0, 0), (0.02, 0.02, 0.02)), ((0.021, 0.0, 0.0), (0.02, 0.02, 0.02))], 0.01, order=1)
    bm = model.build_bulk_model(pm, 1, MAT, broken=False)
    con = contact.build_contact(bm, pm, CON, {})
    X0 = bm.layout.X.copy()
    X0[np.unique(bm.layout.cell_nodes[pm.particle_of_cell == 1])] -= [0.0011, 0.0, 0.0]  # 0.1 mm deep
    X = X0.ravel()
    n = X.size

    def forces(x):  # the contact forces at positions x (a fresh driver: no friction history)
        s = _kernels.solver.ExplicitSolver(bm.blocks, bm.mass, x.reshape(-1, 3))
        c = con.copy()
        s.add_term(c.driver)
        s.initialise()
        return c.driver.node_forces().ravel()

    eps = 1e-9
    Kr = np.zeros((n, n))
    for j in range(n):
        d = np.zeros(n)
        d[j] = eps
        Kr[:, j] = -(forces(X + d) - forces(X - d)) / (2 * eps)
    Kr = 0.5 * (Kr + Kr.T)
    Km = dense_operator(con.driver, bm.layout.n_nodes)
    s = 1 / np.sqrt(np.repeat(bm.mass, 3))
    real, mod = (s[:, None] * K * s[None, :] for K in (Kr, Km))
    assert np.abs(real).max() > 0  # the cubes do touch
    gap = np.linalg.eigvalsh(mod - real)
    top_real, top_model = np.linalg.eigvalsh(real).max(), np.linalg.eigvalsh(mod).max()
    print(f"[ measured ] face contact at 0.1 mm: real contact omega^2 {top_real:.3e}, model {top_model:.3e}; "
          f"most negative eigenvalue of model - real {gap.min():.2e}")
    assert top_real > 0.1 * top_model  # a real contact, not a brush
    assert gap.min() > -1e-5 * top_model  # central-difference noise only


def test_a_run_at_the_assembled_step_is_stable_and_one_above_the_true_limit_is_not():
    """Two breakable boxes, each stretched (0.01 m/s across 20 mm: CIEs loaded, none damaged), for
    0.1 ms: at the default 0.8 x the assembled step the energy balance closes; at 1.1 x the dense
    system's critical step (2/sqrt(lambda_max)) the run blows up: the estimate sits just below the
    real limit."""
    bm, cm, _ = build("P1 CIEs")
    solver = model.make_solver(bm, 0.0, cm)
    est = time_step.estimate(bm, [cm], solver, "assembled")
    dt_est = model.critical_step(est.omega2, 0.0)
    dt_true = 2 / math.sqrt(dense_system.largest_eigenvalue(dense_system.stiffness(bm, cm), bm.mass))
    X = bm.layout.X

    def stretch(dt):
        c = cm.copy()
        s = model.make_solver(bm, dt, c)
        v0 = np.zeros_like(X)
        v0[:, 0] = 0.5 * (X[:, 0] % 0.021)  # 0 to 0.01 m/s across each box
        s.set_velocity(v0)
        s.initialise()
        try:
            s.advance(int(1e-4 / dt))
        except RuntimeError:
            return math.inf
        e = s.energies()
        err = abs(e["W"] + e["E0"] - e["Es"] - e["Ek"] - e["Ed"] - e["Ef"] - e["Edamp"]) / e["E0"]
        return err if np.isfinite(err) else math.inf

    good, bad = stretch(0.8 * dt_est), stretch(1.1 * dt_true)
    print(f"[ measured ] stretched breakable boxes: assembled step / true limit {dt_est / dt_true:.4f}; energy error at "
          f"0.8 x the assembled step {good:.1e}, at 1.1 x the true limit {bad:.1e}")
    assert dt_est < dt_true
    assert good < 2e-2  # the O((omega dt)^2) error of the leapfrog energy, not a growth
    assert bad > 1.0
