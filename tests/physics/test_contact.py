"""Contact in the explicit loop (issue 4, paper Sect. 2.1): the checks with numbers.

Frictionless impact of two cubes (energy, momentum, separation), a block on a rigid platen
(rest and reaction; pushed sideways below / above mu N: stick / slip with E_f = mu N slip),
a block on an inclined platen (sticks below the friction angle, slides above), two tets
joined by an intact CIE (no contact force; after the CIE is removed, contact), the contact
penalty in the stable time step, thread determinism, `fdem contact` end to end, bad input.

A soft material (E = 10 MPa, rho = 1000 kg/m^3) keeps the time steps large and the runs short;
the physics is scale-free."""

import csv
import json
import math

import numpy as np
import pytest

from fdem import _kernels, cli
from fdem.tools import bench
from fdem import config
from fdem.experiments.explicit_run import ELASTIC
from fdem.physics import contact
from fdem.physics.cohesive import COHESIVE
from fdem.physics.contact import CONTACT
from fdem.physics import platens
from fdem.physics.platens import PLATEN
from fdem.geometry import meshing
from fdem.physics import bulk as model
from fdem.fem import dolfinx_backend as B
from fdem.run.driver import Run

MAT = {"law": "neo-hookean", "E": 1e7, "nu": 0.25, "rho": 1000.0}
L, H = 0.02, 0.01  # cube edge, mesh size [m]
G = 10.0


def friction(mu):
    return {"particle_particle": mu, "particle_platen": mu, "broken_interface": mu}


def contact_cfg(mu=0.0, **kw):
    return {**CONTACT.defaults(), "enabled": True, "friction": friction(mu), **kw}


def com(s, m):
    return (m[:, None] * np.asarray(s.x)).sum(axis=0) / m.sum()


# ---------------------------------------------------------------------------------------------
# two cubes: frictionless elastic impact
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", [1, 2])
def test_frictionless_impact_of_two_cubes_conserves_energy_and_momentum_and_they_separate(order):
    pm = meshing.generate_boxes([((0, 0, 0), (L, L, L)), ((L + 0.002, 0.003, 0.001), (L, L, L))], H, order=order)
    bm = model.build_bulk_model(pm, order, MAT, broken=False)
    cm = contact.build_contact(bm, pm, contact_cfg(0.0), {})
    dt = 0.5 * bm.stable_time_step(contact=cm)
    s = model.make_solver(bm, dt, contact=cm)
    cells1 = pm.particle_of_cell == 1
    n0, n1 = np.unique(bm.layout.cell_nodes[~cells1]), np.unique(bm.layout.cell_nodes[cells1])
    v0 = np.zeros_like(bm.layout.X)
    v0[n0, 0], v0[n1, 0] = 1.0, -1.0  # 1 m/s each, towards each other
    s.set_velocity(v0)
    s.initialise()
    m = bm.mass
    E0 = s.energies()["E0"]
    P0 = (m[:, None] * np.asarray(s.v)).sum(axis=0)
    worst = max_contact = 0.0
    n_steps = int(0.02 / dt)
    for _ in range(n_steps // 20):
        s.advance(20)
        e = s.energies()
        worst = max(worst, abs(e["Es"] + e["Ek"] - E0) / E0)
        max_contact = max(max_contact, e["terms"]["contact"]["stored"])
    v = np.asarray(s.v)
    P = (m[:, None] * v).sum(axis=0)
    vx0, vx1 = (m[n0] * v[n0, 0]).sum() / m[n0].sum(), (m[n1] * v[n1, 0]).sum() / m[n1].sum()
    gap = np.asarray(s.x)[n1, 0].min() - np.asarray(s.x)[n0, 0].max()
    dP = np.abs(P - P0).max() / (m.sum() * 1.0)
    print(f"[ measured ] P{order} impact, {bm.n_cells} tets, {s.steps_done} steps: max |E - E0|/E0 = {worst:.2e}, "
          f"|dP|/(M v) = {dP:.1e}, peak contact energy {max_contact / E0:.3f} E0, rebound velocities {vx0:+.3f} "
          f"{vx1:+.3f} m/s, gap {gap * 1e3:.2f} mm")
    assert max_contact > 0.01 * E0  # they did collide
    assert worst < 0.01
    assert dP < 1e-13
    assert vx0 < -0.5 and vx1 > 0.5 and gap > 0  # bounced back and separated
    assert cm.driver.stats()["touching"] == 0 and e["terms"]["contact"]["stored"] == 0.0


# ---------------------------------------------------------------------------------------------
# a block on a rigid platen
# ---------------------------------------------------------------------------------------------

def block_run(mu, platens=None, gravity=(0.0, 0.0, -G)):
    cfg = ELASTIC.defaults()
    cfg["mesh"].update({"shape": "box", "lengths": [L, L, L], "h": H, "order": 1})
    cfg["material"] = dict(MAT)
    cfg["boundary"] = {}
    cfg["contact"] = contact_cfg(mu)
    cfg["platens"] = platens or {"floor": {**PLATEN.defaults(), "at": "z_min"}}
    cfg["loading"]["gravity"] = list(gravity)
    cfg["run"]["threads"] = 2
    config.validate(ELASTIC, cfg)
    return Run.from_config(cfg)


def settle(run, c=1000.0, t=0.03):
    s = run.solver
    s.mass_damping = c
    s.advance(int(t / s.dt))
    s.mass_damping = 0.0


def test_block_on_a_platen_comes_to_rest_with_its_weight_as_reaction():
    run = block_run(0.3)
    settle(run)
    s, m = run.solver, run.model.mass
    row = run.history_row()
    W = m.sum() * G
    print(f"[ measured ] block at rest on a platen: reaction / weight - 1 = {row['platen_floor_force_z_N'] / -W - 1:.1e}, "
          f"max |v| = {np.abs(s.v).max():.1e} m/s, penetration energy {row['Es_contact_J']:.2e} J, "
          f"balance residual {row['energy_residual']:.1e}")
    # the particles push the platen down with their weight
    assert row["platen_floor_force_z_N"] == pytest.approx(-W, rel=1e-6)
    assert row["platen_floor_normal_force_N"] == pytest.approx(W, rel=1e-6)
    # no sideways load: only the tiny shear left in the friction springs by the settling
    assert abs(row["platen_floor_force_x_N"]) < 1e-6 * W and abs(row["platen_floor_force_y_N"]) < 1e-6 * W
    assert np.abs(s.v).max() < 1e-6
    assert abs(row["energy_residual"]) < 1e-3


@pytest.mark.parametrize("push", [0.4, 2.0], ids=["below-mu-N", "above-mu-N"])
def test_block_pushed_sideways_sticks_below_mu_n_and_slides_above_dissipating_mu_n_slip(push):
    mu = 0.3
    run = block_run(mu)
    settle(run)
    s, m = run.solver, run.model.mass
    M = m.sum()
    a = push * mu * G  # sideways load as a body force: F = push x mu N
    s.set_loads(m[:, None] * np.array([a, 0.0, -G]))
    x0, ef0, t0 = com(s, m), s.energies()["terms"]["contact"]["friction"], s.time
    u, N = [], []
    for _ in range(100):
        s.advance(int(2.5e-4 / s.dt))
        u.append(com(s, m)[0] - x0[0])
        N.append(run.contact.driver.platen(0)["normal_force"])
    T, u, N = s.time - t0, np.array(u), np.mean(N)
    Ef = s.energies()["terms"]["contact"]["friction"] - ef0
    e = s.energies()
    res = (e["W"] + e["E0"] - e["Es"] - e["Ek"] - e["Edamp"] - e["Ef"]) / (abs(e["W"]) + e["E0"])
    if push < 1:
        print(f"[ measured ] pushed with 0.4 mu N for {T * 1e3:.0f} ms: max slide {np.abs(u).max() * 1e6:.2f} um "
              f"(elastic pre-slip), E_f = {Ef:.1e} J, balance residual {res:.1e}")
        assert np.abs(u).max() < 5e-6  # stuck: elastic pre-slip only (slides 0.9 mm above mu N)
        assert np.abs(u[50:]).max() < 1.5 * np.abs(u[:50]).max()  # no drift
        assert Ef < 1e-3 * mu * N * 1e-3
    else:
        expected = (a - mu * G) * T * T / 2
        print(f"[ measured ] pushed with 2 mu N for {T * 1e3:.0f} ms: slip {u[-1] * 1e3:.3f} mm "
              f"(rigid-block value {expected * 1e3:.3f} mm), E_f / (mu N slip) - 1 = {Ef / (mu * N * u[-1]) - 1:+.1e}, "
              f"N / weight = {N / (M * G):.4f}, balance residual {res:.1e}")
        assert u[-1] == pytest.approx(expected, rel=0.05)
        assert Ef == pytest.approx(mu * N * u[-1], rel=0.02)
        assert N == pytest.approx(M * G, rel=0.01)
    assert abs(res) < 1e-2


@pytest.mark.parametrize("angle", [20.0, 35.0])
def test_block_on_an_inclined_platen_sticks_below_the_friction_angle_and_slides_above(angle):
    mu = 0.5  # friction angle 26.6 deg
    th = math.radians(angle)
    R = np.array([[math.cos(th), 0, math.sin(th)], [0, 1, 0], [-math.sin(th), 0, math.cos(th)]])
    pm = meshing.transformed(meshing.generate_box((L, L, L), H, order=1), R)  # the block tilted with the slope
    bm = model.build_bulk_model(pm, 1, MAT, broken=False)
    slope = {**PLATEN.defaults(), "at": "point", "point": [0.0, 0.0, 0.0], "normal": list(R[:, 2])}
    cm = contact.build_contact(bm, pm, contact_cfg(mu), {"slope": slope})
    s = model.make_solver(bm, 0.8 * bm.stable_time_step(contact=cm), contact=cm)
    m = bm.mass
    s.set_loads(m[:, None] * np.array([0.0, 0.0, -G]))
    s.initialise()
    sticks = math.tan(th) < mu
    # let the bouncing of the sudden load die out (damped), then watch the block undamped
    s.mass_damping = 1000.0
    s.advance(int(0.02 / s.dt))
    s.mass_damping = 0.0
    down = R[:, 0]  # down the slope
    x0, t0 = com(s, m), s.time
    v0 = (m[:, None] * np.asarray(s.v)).sum(axis=0) @ down / m.sum()
    u = []
    for _ in range(40):
        s.advance(50)
        u.append((com(s, m) - x0) @ down)
    u, T = np.array(u), s.time - t0
    a = max(G * (math.sin(th) - mu * math.cos(th)), 0.0)
    expected = v0 * T + a * T * T / 2
    print(f"[ measured ] slope {angle:.0f} deg, mu = {mu} (friction angle {math.degrees(math.atan(mu)):.1f} deg): "
          f"down-slope motion {u[-1] * 1e6:.3f} um in {T * 1e3:.1f} ms (sliding rigid block from {v0 * 1e3:.2f} mm/s: "
          f"{expected * 1e6:.1f} um)")
    if sticks:
        assert np.abs(u).max() < 1e-8 and abs(v0) < 1e-6
    else:
        assert u[-1] == pytest.approx(expected, rel=0.03)


# ---------------------------------------------------------------------------------------------
# two tets joined by a cohesive element
# ---------------------------------------------------------------------------------------------

def test_two_tets_joined_by_an_intact_cie_never_contact_until_it_is_removed():
    pts = 0.01 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 1], [0.3, 0.3, -1.0]])
    pm = meshing.from_arrays(pts, [[0, 1, 2, 3], [0, 1, 2, 4]])
    coh = {**COHESIVE.defaults(), "enabled": True, "ft_mean": 2e5, "ft_cov": 0.0, "GIc": 1.0, "GIIc": 50.0}
    bm, cm = model.build_breakable_model(pm, 1, MAT, coh)
    assert cm.n_cie == 1
    con = contact.build_contact(bm, pm, contact_cfg(0.3), {}, cohesive=cm)
    s = model.make_solver(bm, 0.5 * bm.stable_time_step(cm, con), cm, con)
    cn = bm.layout.cell_nodes
    up = int(np.argmax(bm.layout.X[cn[:, 3], 2]))  # the upper cell

    def move(vz):  # the two tets towards (vz > 0) or away from each other
        v = np.zeros_like(bm.layout.X)
        v[cn[up], 2], v[cn[1 - up], 2] = -vz, vz
        s.set_velocity(v)
        s.initialise()

    move(0.02)  # pushed together: the intact CIE's compressive penalty lets them overlap a little
    overlap = 0.0
    for _ in range(200):
        s.advance(1)
        x = np.asarray(s.x)
        overlap = max(overlap, _kernels.contact.tet_pair_contact(x[cn[0]], x[cn[1]], 1.0)["overlap_volume"])
        assert s.energies()["terms"]["contact"]["stored"] == 0.0 and not np.any(np.asarray(con.driver.forces()))
    assert cm.elements.n_broken == 0 and con.driver.stats()["pairs"] == 0
    assert overlap > 1e-6 * np.asarray(bm.bulk.volume).min()
    move(-5.0)  # pulled apart: the CIE fails and is removed, its faces become contact surface
    for _ in range(100):
        s.advance(10)
        if cm.elements.n_broken:
            break
    assert cm.elements.n_broken == 1
    s.advance(200)
    move(0.5)  # pushed together again: now they touch
    peak_e = peak_f = 0.0
    for _ in range(300):
        s.advance(10)
        peak_e = max(peak_e, s.energies()["terms"]["contact"]["stored"])
        peak_f = max(peak_f, np.abs(np.asarray(con.driver.forces())).max())
    v = np.asarray(s.v)
    e = s.energies()
    res = (e["W"] + e["E0"] - e["Es"] - e["Ek"] - e["Ef"] - e["Ed"]) / (abs(e["W"]) + e["E0"])
    print(f"[ measured ] intact CIE: max overlap {overlap:.2e} m^3 with zero contact force; after removal: peak "
          f"contact energy {peak_e:.2e} J, peak nodal force {peak_f:.2e} N, rebound {v[cn[up], 2].mean():+.3f} m/s, "
          f"balance residual {res:.1e}")
    assert peak_e > 0 and peak_f > 0
    assert v[cn[up], 2].mean() > 0.2 and v[cn[1 - up], 2].mean() < -0.2  # they bounced apart
    assert abs(res) < 1e-2


# ---------------------------------------------------------------------------------------------
# time step, determinism, end to end, bad input
# ---------------------------------------------------------------------------------------------

def test_contact_penalty_enters_the_stable_time_step():
    pm = meshing.generate_boxes([((0, 0, 0), (L, L, L)), ((L + 0.002, 0.003, 0.001), (L, L, L))], H, order=1)
    bm = model.build_bulk_model(pm, 1, MAT, broken=False)
    cm = contact.build_contact(bm, pm, contact_cfg(0.0, eps_p=10 * MAT["E"]), {})
    dt_bulk, dt_c = bm.stable_time_step(), bm.stable_time_step(contact=cm)
    n1 = np.unique(bm.layout.cell_nodes[pm.particle_of_cell == 1])

    def impact(dt):
        s = model.make_solver(bm, dt, contact=cm)
        v0 = np.zeros_like(bm.layout.X)
        v0[:, 0] = 1.0
        v0[n1, 0] = -1.0
        s.set_velocity(v0)
        s.initialise()
        try:
            s.advance(int(0.02 / dt))
        except RuntimeError:
            return math.inf
        e = s.energies()
        return abs(e["Es"] + e["Ek"] - e["E0"]) / e["E0"]

    good, bad = impact(0.9 * dt_c), impact(0.9 * dt_bulk)
    print(f"[ measured ] eps_p = 10 E: stable step {dt_c:.2e} s (bulk alone {dt_bulk:.2e} s); energy error of the "
          f"impact at 0.9 x that step {good:.1e}, at 0.9 x the bulk step {bad:.1e}")
    assert dt_c < 0.5 * dt_bulk
    assert good < 0.01 and bad > 1.0


def test_settling_particles_are_bitwise_identical_on_1_and_2_threads():
    pts, cells, part, lo, hi = bench.loose_cubes(30)
    pm = meshing.from_arrays(pts, cells, part)
    bm = model.build_bulk_model(pm, 1, MAT, broken=False)
    floor = {**PLATEN.defaults(), "at": "point", "point": list(lo), "normal": [0.0, 0.0, 1.0]}
    cm = contact.build_contact(bm, pm, contact_cfg(0.5), {"floor": floor})
    node_particle = np.zeros(bm.layout.n_nodes, dtype=np.int64)
    node_particle[bm.layout.cell_nodes.ravel()] = np.repeat(pm.particle_of_cell, 4)
    v_particle = np.random.default_rng(2).uniform(-1, 1, size=(30, 3)) - np.array([0.0, 0.0, 1.0])
    v0 = v_particle[node_particle]
    out = []
    try:
        for nt in (1, 2):
            _kernels.set_num_threads(nt)
            c = cm.copy()  # a fresh contact state for each run
            s = model.make_solver(bm, 0.8 * bm.stable_time_step(c), contact=c)
            s.set_loads(bm.mass[:, None] * np.array([0.0, 0.0, -G]))
            s.set_velocity(v0)
            s.initialise()
            s.advance(600)
            out.append((np.array(s.x), s.energies(), c.driver.stats()))
    finally:
        _kernels.set_num_threads(2)
    (x1, e1, st1), (x2, e2, st2) = out
    print(f"[ measured ] 30 loose cubes, 600 steps: {st1['touching']} tet-tet and {st1['touching_platen']} platen "
          f"couples in contact, E_f = {e1['terms']['contact']['friction']:.2e} J")
    assert st1["touching"] > 0 and e1["terms"]["contact"]["friction"] > 0
    assert np.array_equal(x1, x2) and e1 == e2


FAST = ["--set", "mesh.h=0.02", "--set", "mesh.order=1", "--set", "mesh.layout=broken", "--set", "cohesive.enabled=true",
        "--set", "cohesive.ft_mean=2e6", "--set", "time.duration=4e-4", "--set", "platens.top.velocity=[0,0,-2.0]",
        "--set", "output.field_interval=2e-4", "--no-progress"]


def test_fdem_contact_crushes_a_breakable_sphere_between_platens_with_energy_balance(tmp_path):
    out = tmp_path / "run"
    assert cli.main(["contact", *FAST, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader(open(out / "history.csv")))
    last = {k: float(v) for k, v in rows[-1].items()}
    print(f"[ measured ] fdem contact, breakable P1 sphere: top platen {last['platen_top_force_z_N']:.0f} N, bottom "
          f"{last['platen_bottom_force_z_N']:.0f} N, W = {last['W_J']:.3e} J (platens {last['W_platens_J']:.3e}), "
          f"E_s contact {last['Es_contact_J']:.3e} J, residual max {summary['energy_residual_max']:.1e}")
    assert summary["command"] == "contact"
    for key in ("Es_contact_J", "Ef_contact_J", "W_platens_J", "contact_pairs", "contact_touching", "contact_entry_energy_J",
                "platen_top_force_z_N", "platen_top_disp_z_m", "platen_bottom_normal_force_N"):
        assert key in rows[0]
    assert last["platen_top_disp_z_m"] == pytest.approx(-2.0 * last["time_s"], rel=1e-9)
    assert last["platen_top_force_z_N"] > 0 and last["platen_bottom_force_z_N"] < 0  # squeezed from both sides
    assert last["W_platens_J"] == pytest.approx(last["W_J"], rel=1e-12)  # the platens are the only loading
    assert abs(summary["energy_residual"]) < 1e-4
    assert (out / "fields.pvd").exists() and summary["platen_top_max_normal_force_N"] > 0


def test_contact_run_is_bitwise_identical_on_1_and_2_threads(tmp_path):
    texts = []
    for nt in (1, 2):
        out = tmp_path / f"t{nt}"
        assert cli.main(["contact", *FAST, "--set", "time.duration=1.5e-4", "--set", f"run.threads={nt}",
                         "--set", "output.field_interval=-1", "--out", str(out)]) == 0
        texts.append((out / "history.csv").read_text())
    _kernels.set_num_threads(2)
    assert texts[0] == texts[1]


@pytest.mark.parametrize("setting, message", [
    ("contact.eps_p=-1.0", "contact.eps_p must be >= 0"),
    ("contact.kt_ratio=0", "contact.kt_ratio must be positive"),
    ("contact.friction.particle_platen=-0.1", "contact.friction.particle_platen must be >= 0"),
    ("contact.epsp=1e9", "unknown config key 'contact.epsp'"),
    ("platens.top.at=middle", "platens.top.at must be one of"),
    ("platens.top.normal=[0,0,0]", "platens.top.normal must not be zero"),
    ("platens.top.speed=1.0", "unknown config key 'platens.top.speed'"),
    ("contact.enabled=false", "platens are defined but contact.enabled = false"),
])
def test_bad_contact_setting_gives_one_clear_error(tmp_path, capsys, setting, message):
    code = cli.main(["contact", *FAST, "--set", setting, "--out", str(tmp_path / "bad")])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert not (tmp_path / "bad" / "summary.json").exists()


def test_contact_helpers_exterior_faces_and_platen_planes():
    # two tets sharing a face, one particle: 6 exterior faces; two particles: 8
    vertices = np.array([[0, 1, 2, 3], [0, 1, 2, 4]], dtype=np.int32)
    c, f = contact.exterior_faces(vertices, np.array([0, 0]))
    assert len(c) == 6 and not np.any((f == 3))  # local face 3 (opposite vertex 3 / 4) is the shared one
    assert len(contact.exterior_faces(vertices, np.array([0, 1]))[0]) == 8
    X = np.array([[0.0, 0, 0], [1, 2, 3]])
    p, n = platens._platen_plane({**PLATEN.defaults(), "at": "z_max", "gap": 0.5}, X, "top")
    assert np.allclose(n, [0, 0, -1]) and p[2] == pytest.approx(3.5)
    p, n = platens._platen_plane({**PLATEN.defaults(), "at": "point", "point": [1, 1, 1], "normal": [0, 3, 4]}, X, "p")
    assert np.allclose(n, [0, 0.6, 0.8]) and np.allclose(p, 1)
    pm = meshing.generate_box((L, L, L), H, order=1)
    bm = model.build_bulk_model(pm, 1, MAT, broken=False)
    cm = contact.build_contact(bm, pm, contact_cfg(), {"p": PLATEN.defaults()})
    assert cm.eps_p == MAT["E"]  # eps_p = 0: E
    assert cm.platens.items[0].penalty == pytest.approx(8 * cm.eps_p / cm.driver.mean_face_height)  # penalty = 0: automatic
    assert cm.driver.n_active == len(np.unique(contact.exterior_faces(
        B.cell_vertices(pm.mesh), pm.particle_of_cell)[0]))  # P1: the cells with an exterior face
