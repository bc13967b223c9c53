"""The membrane as a force term of a run (paper Sect. 4.2): the structured cylinder (outward,
no handedness), the parameters (defaults, one ConfigError per bad value), the nodes appended
after the particles', and a membrane cylinder under internal pressure: its radius and hoop
stress against the thin-shell solution of the Ogden law, the pressure's work p dV, the energy
balance. A small soft box in the middle is the (idle) bulk the solver needs."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from fdem import _kernels
from fdem.errors import ConfigError
from fdem.geometry import meshing
from fdem.physics import bulk
from fdem.physics import membrane as mm
from fdem.physics.pressure import PressureLoad
from fdem.run.driver import Run
from fdem.run.stages import Every, Stage

SOFT = {"law": "neo-hookean", "E": 1e5, "nu": 0.25, "rho": 1000.0}


def idle_box(z=0.04, broken=False):
    pm = meshing.generate_box((0.02, 0.02, 0.02), 0.02, order=1, origin=(-0.01, -0.01, z))
    return bulk.build_bulk_model(pm, 1, SOFT, broken=broken)


def test_the_cylinder_mesh_is_outward_even_and_its_rings_are_the_ends():
    m = mm.cylinder_membrane(0.15, 0.3, z0=0.01, edge_length=0.01)
    assert m.n_theta % 2 == 0 and m.n_theta >= 2 * math.pi * 0.15 / 0.01
    assert m.n_z == 30
    X, T = m.X, m.triangles
    n = np.cross(X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]])
    c = X[T].mean(axis=1)
    radial = np.einsum("ij,ij->i", n, np.c_[c[:, :2], np.zeros(len(c))])
    assert np.all(radial > 0)  # every normal points away from the axis
    assert np.allclose(X[m.bottom, 2], 0.01) and np.allclose(X[m.top, 2], 0.31)
    assert np.allclose(np.linalg.norm(X[:, :2], axis=1), 0.15)
    # the area is the polygon prism's lateral area; every quad is split along alternating diagonals
    A = 0.5 * np.linalg.norm(n, axis=1).sum()
    assert A == pytest.approx(m.n_theta * 2 * 0.15 * math.sin(math.pi / m.n_theta) * 0.3, rel=1e-12)
    edges = {tuple(sorted(e)) for t in T for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
    diag = [e for e in edges if e[0] // m.n_theta != e[1] // m.n_theta and e[0] % m.n_theta != e[1] % m.n_theta]
    assert len(diag) == m.n_theta * m.n_z


def test_thin_end_rows_at_the_rings_and_even_rows_between():
    # membrane.end_row_height: the rows at the clamped rings are 1 mm high, the others share the rest
    m = mm.cylinder_membrane(0.15, 0.3, z0=0.01, edge_length=0.01, end_row=1e-3)
    assert m.n_z == 2 + math.ceil((0.3 - 2e-3) / 0.01)
    z = m.X[:: m.n_theta, 2] - 0.01  # one node per row level
    assert z[0] == 0.0 and z[1] == pytest.approx(1e-3, abs=1e-15) and z[-2] == pytest.approx(0.3 - 1e-3, abs=1e-15)
    assert z[-1] == pytest.approx(0.3, abs=1e-15)
    assert np.allclose(np.diff(z[1:-1]), (0.3 - 2e-3) / (m.n_z - 2), rtol=1e-12)
    assert np.allclose(m.X[m.top, 2], 0.31) and len(m.triangles) == 2 * m.n_theta * m.n_z
    with pytest.raises(ConfigError, match="end row height must lie in"):
        mm.cylinder_membrane(0.15, 0.3, end_row=0.08)


def test_defaults_and_one_clear_error_per_bad_value():
    cfg = mm.membrane_config()
    assert cfg["law"] == "ogden" and cfg["ogden_mu"] == [0.63e6, 0.0012e6, -0.01e6] and cfg["ogden_alpha"] == [1.3, 5.0, -2.0]
    assert mm.initial_shear_modulus(cfg) == pytest.approx(0.4225e6)
    assert mm.initial_shear_modulus(mm.membrane_config({"law": "neo-hookean"})) == pytest.approx(0.4225e6)
    assert mm.contact_skin(cfg) == pytest.approx(0.5 * cfg["thickness"])
    assert mm.contact_penalty(cfg) == pytest.approx(100 * 3 * 0.4225e6 / cfg["thickness"])
    bad = [({"thickness": 0.0}, "membrane.thickness"), ({"thickness": -1e-3}, "membrane.thickness"),
           ({"density": 0.0}, "membrane.density"), ({"law": "mooney"}, "membrane.law"),
           ({"ogden_mu": [-0.63e6, 0.0, 0.0]}, "mu0"), ({"shear_modulus": 0.0}, "membrane.shear_modulus"),
           ({"ogden_mu": [0.63e6, 0.0012e6, 0.01e6]}, "tension-field"), ({"ogden_alpha": [1.3, 0.0, -2.0]}, "alpha_p = 0"),
           ({"n_theta": 7}, "even"), ({"contact": {"friction": -0.1}}, "membrane.contact.friction"),
           ({"contact": {"penalty": 0.0}}, "membrane.contact.penalty"), ({"edge_length": 0.0}, "membrane.edge_length"),
           ({"ogden_mu": [1.0, 2.0]}, "list of 3"), ({"thickness": "thin"}, "membrane.thickness"), ({"tickness": 1e-3}, "tickness")]
    for values, where in bad:
        with pytest.raises(ConfigError, match=where.replace(".", r"\.").replace("(", r"\(")):
            mm.membrane_config(values)
    # the plain law accepts a term with mu_p alpha_p < 0 as long as mu0 > 0
    cfg2 = mm.membrane_config({"tension_field": False, "ogden_mu": [0.63e6, 0.0012e6, 0.01e6]})
    assert mm.law_params(cfg2).n_terms == 3
    assert mm.law_params(mm.membrane_config({"ogden_mu": [0.63e6, 0.0, -0.01e6]})).n_terms == 2


def test_membrane_nodes_are_appended_after_the_particles_and_swept_apart():
    bm = idle_box(broken=True)  # broken layout: the fused sweep, the membrane nodes after it
    mesh = mm.cylinder_membrane(0.05, 0.06, n_theta=16, n_z=3)
    cfg = mm.membrane_config()
    model, mem = mm.attach_membrane(bm, mesh, cfg)
    n0 = bm.layout.n_nodes
    assert mem.offset == n0 and model.layout.n_nodes == n0 + mesh.n_nodes
    assert np.array_equal(model.layout.X[n0:], mesh.X) and np.array_equal(model.mass[:n0], bm.mass)
    assert model.mass[n0:].sum() == pytest.approx(cfg["density"] * cfg["thickness"] * 0.5 * np.linalg.norm(
        np.cross(mesh.X[mesh.triangles[:, 1]] - mesh.X[mesh.triangles[:, 0]], mesh.X[mesh.triangles[:, 2]] - mesh.X[mesh.triangles[:, 0]]),
        axis=1).sum(), rel=1e-12)
    assert np.array_equal(mem.triangles, mesh.triangles + n0) and np.array_equal(mem.bottom, mesh.bottom + n0)
    X, mass, off = mm.combined_nodes(bm.layout.X, bm.mass, mesh.X, mem.mass)
    assert off == n0 and np.array_equal(X, model.layout.X) and np.array_equal(mass, model.mass)
    run = Run(model, [mem], time={"dt": 0.0, "safety": 0.8}, damping={"mass": 0.0}, threads=1)
    assert run.solver.n_nodes == n0 + mesh.n_nodes and run.solver.fused
    # the element bound with the solver's masses is the membrane's own; it sets dt here
    assert mem.omega2(model.mass) == pytest.approx(mem.kernel.element_bound(), rel=1e-12)
    assert run.dt_stable == pytest.approx(2 / math.sqrt(bm.omega2() + mem.kernel.element_bound()), rel=1e-12)
    # a term that declares on_bulk_nodes() = false may not act on a bulk node
    bad = _kernels.membrane.Elements(np.array([[0, 1, 2]], dtype=np.int32), model.layout.X, mm.law_params(cfg))
    solver = bulk.make_solver(model, run.dt)
    with pytest.raises(ValueError, match="on_bulk_nodes"):
        solver.add_term(bad)


def test_a_membrane_cylinder_under_internal_pressure_takes_the_thin_shell_radius_and_hoop_stress():
    """An open cylinder, its end rings held in z only (radially free), internal pressure p
    rising over 30 ms, mass damping: the uniform state lambda_z = 1, lambda_theta = r/R. Thin
    shell: p r = N_theta = sigma_theta t, r = lambda R, t = t0/lambda (incompressible),
    sigma_theta = sum mu_p (lambda^a_p - lambda^-a_p) (lambda_3 = 1/lambda). The polygon of n
    facets carries p R lambda cos(pi/n) = N_theta (its nodes are on the circle r)."""
    cfg = mm.membrane_config()
    R, H, n = 0.1, 0.1, 48
    t0 = cfg["thickness"]
    mesh = mm.cylinder_membrane(R, H, n_theta=n, n_z=6)
    model, mem = mm.attach_membrane(idle_box(), mesh, cfg)
    p = 5e3
    load = PressureLoad(mem.triangles[:, [0, 2, 1]], model.layout.X, p, ramp=0.03)  # inner side: n into the sample
    run = Run(model, [mem, load], time={"dt": 0.0, "safety": 0.8}, damping={"mass": 800.0}, threads=1)
    rings = np.concatenate([mem.bottom, mem.top]).astype(np.int64)
    run.solver.set_prescribed(3 * rings + 2, np.zeros(len(rings)))

    def volume(x):  # the closed polyhedron: lateral triangles + the two ring caps (divergence theorem, origin on the bottom cap)
        a, b, c = (x[mem.triangles[:, k]] for k in range(3))
        xy = x[mem.top, :2]
        cap = 0.5 * np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
        return np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6 + H * cap / 3

    V, P = [], []

    def track(r):
        V.append(volume(r.solver.x))
        P.append(load.kernel.pressure(r.solver.time))

    run.execute([Stage("inflate", duration=0.15)], [Every(1, track, at_end=False)], progress=False)
    x = run.solver.x
    mid = mem.offset + (mesh.n_z // 2) * n + np.arange(n)
    r = np.linalg.norm(x[mid, :2], axis=1)
    lam = r.mean() / R
    law = mm.law_params(cfg)

    def sigma(l):
        return _kernels.membrane.cauchy_stress(law, l, 1.0 / l)

    lam_shell = brentq(lambda l: p * R * l - sigma(l) * t0 / l, 1.0001, 3.0)
    lam_polygon = brentq(lambda l: p * R * l * math.cos(math.pi / n) - sigma(l) * t0 / l, 1.0001, 3.0)
    rows = (np.arange(len(mesh.triangles)) // (2 * n))
    inner = (rows >= 2) & (rows < mesh.n_z - 2)
    s_fe = mem.kernel.stress[inner, 0]
    s_shell = p * lam_shell * R / (t0 / lam_shell)
    V, P = np.array(V), np.array(P)
    W_pdV = np.sum(0.5 * (P[1:] + P[:-1]) * np.diff(V))
    e = run.solver.energies()
    W = e["terms"]["pressure"]["work"]
    res = (e["W"] + e["E0"] - e["Es"] - e["Ek"] - e["Edamp"]) / e["W"]
    print(f"[ measured ] inflated cylinder (Ogden, t0 {t0 * 1e3:g} mm, p {p:g} Pa): lambda {lam:.6f}, thin shell {lam_shell:.6f} "
          f"({lam / lam_shell - 1:+.1e}), polygon {lam_polygon:.6f} ({lam / lam_polygon - 1:+.1e}); sigma_theta {s_fe.mean():.5e} Pa, "
          f"thin shell {s_shell:.5e} ({s_fe.mean() / s_shell - 1:+.1e}); W_p / int p dV - 1 = {W / W_pdV - 1:.1e}, "
          f"W_p = {W:.4f} J, balance residual {res:.1e}, {run.step} steps")
    assert np.ptp(r) < 1e-9 * R
    assert lam == pytest.approx(lam_shell, rel=1e-2)
    assert lam == pytest.approx(lam_polygon, rel=1e-4)
    assert s_fe.mean() == pytest.approx(s_shell, rel=1e-2)
    assert np.ptp(s_fe) < 1e-3 * s_fe.mean()
    assert np.all(mem.kernel.state[inner] == 0)  # taut
    assert W == pytest.approx(W_pdV, rel=1e-4)
    assert abs(res) < 1e-4
    assert mem.energy()["stored"] == pytest.approx(e["Es"] - bulk_energy(run), rel=1e-12)
    row = run.history_row()
    assert row["Es_membrane_J"] == mem.energy()["stored"] and row["membrane_stretch_max"] == pytest.approx(lam, rel=1e-3)


def bulk_energy(run):
    return run.solver.energies()["Es"] - sum(t["stored"] for t in run.solver.energies()["terms"].values())


def test_the_pressure_work_of_a_constant_pressure_is_p_times_the_volume_change():
    """A step pressure (held from the first step) on the same cylinder: W = p (V - V0)."""
    cfg = mm.membrane_config({"law": "neo-hookean"})
    R, H, n = 0.1, 0.1, 32
    mesh = mm.cylinder_membrane(R, H, n_theta=n, n_z=4)
    model, mem = mm.attach_membrane(idle_box(), mesh, cfg)
    p = 3e3
    load = PressureLoad(mem.triangles[:, [0, 2, 1]], model.layout.X, p, ramp=0.0, t_start=-1.0)
    run = Run(model, [mem, load], time={"dt": 0.0, "safety": 0.8}, damping={"mass": 800.0}, threads=1)
    rings = np.concatenate([mem.bottom, mem.top]).astype(np.int64)
    run.solver.set_prescribed(3 * rings + 2, np.zeros(len(rings)))

    def volume(x):
        a, b, c = (x[mem.triangles[:, k]] for k in range(3))
        xy = x[mem.top, :2]
        cap = 0.5 * np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
        return np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6 + H * cap / 3

    V0 = volume(run.solver.x)
    run.execute([Stage("inflate", duration=0.1)], [], progress=False)
    e = run.solver.energies()
    W = e["terms"]["pressure"]["work"]
    dV = volume(run.solver.x) - V0
    print(f"[ measured ] constant pressure {p:g} Pa: W_p / (p dV) - 1 = {W / (p * dV) - 1:.1e} (dV = {dV:.4e} m^3)")
    assert W == pytest.approx(p * dV, rel=1e-9)


def _check_outward_closed(X, tri, volume):
    a, b, c = X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]]
    V = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6  # divergence theorem: > 0 iff outward
    assert V == pytest.approx(volume, rel=1e-10)


@pytest.mark.parametrize("order", [1, 2])
def test_particle_surface_triangles_are_outward_and_close_the_particle(order):
    pm = meshing.generate_box((0.02, 0.03, 0.01), 0.01, order=order, origin=(0.1, 0.0, 0.0))
    bm = bulk.build_bulk_model(pm, order, SOFT, broken=True)
    tri = mm.particle_surface_triangles(bm, pm)
    _check_outward_closed(bm.layout.X, tri, 0.02 * 0.03 * 0.01)
    n_faces = len(tri) // (4 if order == 2 else 1)
    assert len(tri) == n_faces * (4 if order == 2 else 1)


def test_fracture_faces_of_removed_cies_are_outward_triangles_of_both_sides():
    """Every CIE of a breakable box taken as removed: its two faces (one per cell), outward from
    their own cells; with the exterior faces they close every tet (total volume = the box's)."""
    from fdem.physics.cohesive import COHESIVE

    pm = meshing.generate_box((0.02, 0.02, 0.02), 0.01, order=1)
    bm, coh = bulk.build_breakable_model(pm, 1, {**SOFT, "E": 40e9}, {**COHESIVE.defaults(), "enabled": True})
    X = bm.layout.X
    cells = np.asarray(coh.cells).ravel()
    faces = np.asarray(coh.local_facets).ravel()
    frac = mm.surface_triangles(bm.layout.cell_nodes, X, cells, faces)
    assert len(frac) == 2 * coh.n_cie
    _check_outward_closed(X, np.vstack([mm.particle_surface_triangles(bm, pm), frac]), 0.02 ** 3)
    assert len(mm.fracture_triangles(bm, coh)) == 0  # none removed yet
