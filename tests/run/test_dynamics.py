"""Physics checks of the bulk explicit engine: objectivity, conservation, wave speed, and the
stability limit."""

import math

import numpy as np
import pytest

from fdem import config
from fdem.geometry import meshing
from fdem.errors import ConfigError, InstabilityError
from fdem.physics.bulk import build_bulk_model, dilatational_wave_speed, make_solver
from fdem.experiments import explicit_run
from fdem.experiments.explicit_run import ELASTIC
from fdem.run.driver import Run

MAT = {"law": "neo-hookean", "E": 40e9, "nu": 0.2, "rho": 2700.0}


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("law", ["neo-hookean", "svk"])
def test_rigid_rotation_90_degrees_has_no_strain_energy_and_no_force(order, law):
    particles = meshing.generate_sphere(0.06, 0.02, order=order)
    model = build_bulk_model(particles, order, {**MAT, "law": law}, broken=False)
    X = model.layout.X
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + K + K @ K  # Rodrigues with theta = 90 degrees
    x = X @ R.T + np.array([0.1, -0.2, 0.3])
    f = model.bulk.internal_force(x)
    # Scale: the force of a unit strain on one element, E * h^2.
    assert np.abs(f).max() < 1e-9 * MAT["E"] * 0.02**2
    assert abs(model.bulk.strain_energy(x)) < 1e-12 * MAT["E"] * 0.06**3
    # ... and a 1 % stretch is not zero, so the check can fail.
    assert np.abs(model.bulk.internal_force(1.01 * x)).max() > 1e-3 * MAT["E"] * 0.02**2


def _bar(order, h=0.05, L=1.0):
    return meshing.generate_box([L, 0.1, 0.1], h, order=1), L


def test_free_vibration_energy_drift_below_0p1_percent_over_10000_steps():
    particles, L = _bar(1, h=0.05)
    model = build_bulk_model(particles, 1, MAT, broken=False)
    dt = 0.8 * model.stable_time_step()
    solver = make_solver(model, dt)
    X = model.layout.X
    v0 = np.zeros_like(X)
    v0[:, 2] = 0.05 * np.sin(math.pi * X[:, 0] / L)  # bending
    v0[:, 0] = 0.05 * np.cos(math.pi * X[:, 0] / L)  # and stretching
    solver.set_velocity(v0)
    solver.initialise()
    E0 = solver.energies()["E0"]
    worst = 0.0
    for _ in range(100):
        solver.advance(100)
        e = solver.energies()
        worst = max(worst, abs(e["Es"] + e["Ek"] - E0) / E0)
    assert solver.steps_done == 10_000
    assert worst < 1e-3, f"energy drift {worst:.2e}"
    # the motion did exchange energy between kinetic and strain
    assert e["Es"] > 1e-3 * E0


def test_linear_momentum_conserved_to_round_off():
    particles = meshing.generate_sphere(0.06, 0.02, order=2)
    model = build_bulk_model(particles, 2, MAT, broken=False)
    solver = make_solver(model, 0.5 * model.stable_time_step())
    rng = np.random.default_rng(3)
    solver.set_velocity(rng.uniform(-1, 1, size=model.layout.X.shape))
    solver.initialise()
    m = np.asarray(solver.mass)[:, None]
    p0 = (m * solver.v).sum(axis=0)
    solver.advance(1000)
    p1 = (m * solver.v).sum(axis=0)
    scale = (m * np.abs(solver.v)).sum()
    assert np.abs(p1 - p0).max() < 1e-12 * scale
    assert np.abs(solver.x - model.layout.X).max() > 1e-5  # it moved and deformed


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("nu", [0.0, 0.25])
def test_dilatational_wave_speed_in_a_bar(order, nu):
    """First longitudinal mode of a free-free bar, v = v0 cos(pi x / L): the end displacement
    returns to zero after half a period, t = L / c. With nu > 0 the lateral motion is blocked
    (uniaxial strain), so c is the dilatational speed; with nu = 0, c = sqrt(E / rho)."""
    L = 1.0
    particles = meshing.generate_box([L, 0.1, 0.1], 0.05, order=1)
    mat = {**MAT, "nu": nu}
    model = build_bulk_model(particles, order, mat, broken=False)
    c = dilatational_wave_speed(mat["E"], nu, mat["rho"])
    solver = make_solver(model, 0.8 * model.stable_time_step())
    X = model.layout.X
    if nu > 0:
        lateral = np.concatenate([3 * np.arange(len(X)) + 1, 3 * np.arange(len(X)) + 2]).astype(np.int64)
        solver.set_prescribed(lateral, np.zeros(len(lateral)))
    v0 = np.zeros_like(X)
    v0[:, 0] = 1e-2 * np.cos(math.pi * X[:, 0] / L)
    solver.set_velocity(v0)
    solver.initialise()
    end = np.flatnonzero(X[:, 0] < 1e-9)
    t_prev, u_prev = 0.0, 0.0
    t_half = None
    while solver.time < 1.5 * L / c:
        solver.advance(1)
        u = float(np.mean(solver.x[end, 0] - X[end, 0]))
        if u_prev < 0 and u >= 0 or u_prev > 0 and u <= 0:
            if solver.time > 0.25 * L / c:
                t_half = t_prev + (solver.time - t_prev) * u_prev / (u_prev - u)
                break
        t_prev, u_prev = solver.time, u
    assert t_half is not None
    c_measured = L / t_half
    assert abs(c_measured / c - 1) < 0.02, f"c = {c_measured:.1f} m/s, expected {c:.1f}"


def _small_cfg(**sets):
    over = ["mesh.h=0.03", "mesh.order=1", "time.duration=2e-5", "output.field_interval=-1"]
    over += [f"{k}={v}" for k, v in sets.items()]
    return config.load(ELASTIC, overrides=over)


def test_time_step_above_stable_estimate_is_refused():
    cfg = _small_cfg()
    dt_stable = Run.from_config(cfg).dt_stable
    with pytest.raises(ConfigError, match="exceeds the stable time step"):
        Run.from_config(_small_cfg(**{"time.dt": 1.5 * dt_stable}))


def test_instability_is_detected_and_stops_the_run(tmp_path):
    cfg = _small_cfg(**{"time.duration": 5e-4})
    run = Run.from_config(cfg)
    run.solver.dt = 2.5 * run.dt_stable  # bypass the check, as a wrong estimate would
    run.dt = run.solver.dt
    with pytest.raises(InstabilityError, match="unstable|non-finite|blow-up|inverted"):
        explicit_run.execute(run, cfg, tmp_path / "out", "elastic", progress=False)
    assert not (tmp_path / "out" / "summary.json").exists()
    assert not (tmp_path / "out" / "history.csv").exists()
    assert (tmp_path / "out" / "error.txt").read_text().strip()


@pytest.mark.parametrize("damping", ["damping.mass=2000.0", "damping.bulk_viscosity=0.2"])
def test_damping_dissipates_and_the_balance_still_closes(tmp_path, damping):
    # The caps squeeze for 0.3 ms, then the top is released and the sphere rings down. The
    # sudden release excites the highest modes, whose central-difference energy error is
    # O((omega dt)^2): a small safety factor keeps that part below 1e-3 (0.15 of the assembled
    # step is about the 0.25 of the element bound's step that this test used before).
    common = ["mesh.h=0.02", "mesh.order=1", "time.duration=6e-4", "output.field_interval=-1", "time.safety=0.15"]
    s = explicit_run.run(config.load(ELASTIC, overrides=common + [damping]), tmp_path / "out", progress=False)
    assert s["Edamp_J"] > 0.05 * s["W_J"]
    assert s["energy_residual_max"] < 3e-3
    undamped = explicit_run.run(config.load(ELASTIC, overrides=common), tmp_path / "u", progress=False)
    assert s["Ek_J"] + s["Es_J"] < 0.95 * (undamped["Ek_J"] + undamped["Es_J"])


def test_free_fall_under_gravity_is_exact_and_the_work_becomes_kinetic_energy():
    particles = meshing.generate_box([0.05, 0.05, 0.05], 0.025, order=1)
    model = build_bulk_model(particles, 2, MAT, broken=False)
    solver = make_solver(model, 0.8 * model.stable_time_step())
    g = np.array([0.0, -3.0, -9.81])
    solver.set_loads(model.mass[:, None] * g[None, :])
    solver.initialise()
    solver.advance(500)
    t = solver.time
    # a uniform acceleration does not deform the body: x = X + g t^2 / 2 to round-off
    np.testing.assert_allclose(solver.x - model.layout.X, np.broadcast_to(0.5 * g * t**2, solver.x.shape), rtol=1e-9, atol=1e-15)
    e = solver.energies()
    M = model.mass.sum()
    assert abs(e["W"] - 0.5 * M * np.dot(g, g) * t**2) < 1e-9 * e["W"]
    assert abs(e["Ek"] - e["W"]) < 1e-9 * e["W"]
    assert abs(e["Es"]) < 1e-9  # J: round-off of E * V * 1e-16


def test_support_reaction_of_a_column_under_gravity_equals_its_weight(tmp_path):
    cfg = config.load(ELASTIC, overrides=[
        "mesh.shape=box", "mesh.lengths=[0.02, 0.02, 0.1]", "mesh.h=0.01", "mesh.order=1",
        "loading.gravity=[0, 0, -9.81]", "boundary.top.select=z_max", "boundary.top.components=x",
        "boundary.top.until=1e-9", "boundary.bottom.depth=1e-6", "damping.mass=3000.0",
        "time.duration=8e-3", "output.field_interval=-1"])
    run = Run.from_config(cfg)
    explicit_run.execute(run, cfg, tmp_path / "col", "elastic", progress=False)
    weight = run.model.mass.sum() * 9.81
    Rz = run.node_sets.reactions(run.solver)["bottom"][2]
    assert abs(Rz - weight) < 1e-3 * weight  # damped to rest: the base carries the weight
