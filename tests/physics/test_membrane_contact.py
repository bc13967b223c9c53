"""Membrane-particle contact in the explicit loop (paper Sect. 4.2; fdem::membrane::ParticleContact):
the checks with numbers.

A box particle (gmsh tets) inside a membrane cylinder with clamped end rings: pressed into the
membrane by a load (equilibrium: no particle node, edge point or face point outside the
membrane, no membrane node inside the particle, contact forces equal and opposite, load = contact
force = ring reactions within 1 %), bouncing off it (energy balance within 1 %, with and
without friction), contact forces = -dU/dx by central differences with zero resultant and
moment, 1 vs 2 threads bitwise, broken and continuous layouts alike, and the time-step bound
with the default penalty next to the rock's.

Soft, light particles (E = 10 MPa) and penalty factor 10 keep the runs short; the mechanics is
the same at the defaults (docs/membrane.md)."""

import math

import numpy as np
import pytest

from fdem import _kernels
from fdem.geometry import meshing
from fdem.physics import bulk
from fdem.physics import membrane as mm
from fdem.run.driver import Run
from fdem.run.stages import Every, Stage

GRAIN = {"law": "neo-hookean", "E": 1e7, "nu": 0.25, "rho": 300.0}
R, H, A = 0.05, 0.06, 0.02  # membrane radius and height, box edge [m]


def make_scene(mu=0.0, gap=0.5e-3, broken=False, penalty=10.0, threads=1, damping=0.0):
    """The box (edge A, h = A/2) 'gap' inside the skin's reach of the membrane at theta = 0."""
    cfg = mm.membrane_config({"contact": {"friction": mu, "penalty": penalty}})
    mesh = mm.cylinder_membrane(R, H, -H / 2, n_theta=32, n_z=6)
    skin = mm.contact_skin(cfg)
    # the box's outer corners (x_max, +-A/2, .) skin + gap inside the polygon's inscribed circle
    r_in = R * math.cos(math.pi / 32)
    xmax = math.sqrt((r_in - skin - gap) ** 2 - (A / 2) ** 2)
    pm = meshing.generate_box((A, A, A), A / 2, order=1, origin=(xmax - A, -A / 2, -A / 2))
    bm = bulk.build_bulk_model(pm, 1, GRAIN, broken=broken)
    model, mem = mm.attach_membrane(bm, mesh, cfg)
    con = mm.build_membrane_contact(mem, mm.particle_surface_triangles(model, pm), model.layout.X, cfg)
    run = Run(model, [mem, con], time={"dt": 0.0, "safety": 0.8}, damping={"mass": damping}, threads=threads)
    rings = np.concatenate([mem.bottom, mem.top]).astype(np.int64)
    dofs = (3 * rings[:, None] + np.arange(3)).ravel()
    run.solver.set_prescribed(dofs, np.zeros(len(dofs)))
    return run, bm, mem, con


def rays_from_axis(points, x, tri):
    """For each point: (its distance from the axis, the distance from the axis at which the ray
    from (0, 0, z) through it meets the membrane), by Moller-Trumbore over all triangles."""
    v0, e1, e2 = x[tri[:, 0]], x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]
    rho = np.linalg.norm(points[:, :2], axis=1)
    hit = np.full(len(points), np.inf)
    for k, p in enumerate(points):
        o = np.array([0.0, 0.0, p[2]])
        d = np.array([p[0], p[1], 0.0]) / rho[k]
        h = np.cross(d, e2)
        a = np.einsum("ij,ij->i", e1, h)
        s = o - v0
        u = np.einsum("ij,ij->i", s, h) / a
        q = np.cross(s, e1)
        v = (q @ d) / a
        t = np.einsum("ij,ij->i", e2, q) / a
        ok = (np.abs(a) > 1e-300) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        hit[k] = t[ok].min() if ok.any() else np.inf
    return rho, hit


def surface_samples(x, tri, n=8):
    """Nodes, n points on every edge and the centroid of every triangle."""
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    s = (np.arange(1, n + 1) / (n + 1))[:, None, None]
    edges = np.concatenate([(1 - s) * p + s * q for p, q in ((a, b), (b, c), (c, a))], axis=0).reshape(-1, 3)
    return np.concatenate([a, edges, (a + b + c) / 3])


def outside_box(points, x, tri):
    """Signed distance of each point from a convex particle (its outward triangles): > 0 outside."""
    a = x[tri[:, 0]]
    n = np.cross(x[tri[:, 1]] - a, x[tri[:, 2]] - a)
    n /= np.linalg.norm(n, axis=1)[:, None]
    return np.max(np.einsum("kj,ij->ik", n, points) - np.einsum("kj,kj->k", n, a)[None, :], axis=1)


def particle_load(run, bm, F):
    f = np.zeros((run.solver.n_nodes, 3))
    f[: bm.layout.n_nodes] = np.asarray(F)[None, :] * (bm.mass / bm.mass.sum())[:, None]
    run.solver.set_loads(f)


def test_a_particle_pressed_into_the_membrane_stays_inside_and_the_forces_balance():
    run, bm, mem, con = make_scene(damping=1500.0)
    F = 20.0
    particle_load(run, bm, [F, 0.0, 0.0])
    gaps = []
    run.execute([Stage("press", duration=0.05)], [Every(50, lambda r: gaps.append(con.kernel.stats()["min_distance"]))], progress=False)
    x = np.asarray(run.solver.x)
    npart = bm.layout.n_nodes
    fc = con.kernel.node_forces()
    Fp, Fm = fc[:npart].sum(axis=0), fc[npart:].sum(axis=0)
    reaction = np.asarray(run.solver.reaction).reshape(-1, 3).sum(axis=0)
    st = con.kernel.stats()
    e = run.solver.energies()
    # independent geometry: particle surface samples inside the membrane, membrane samples outside the particle
    ptri = mm.particle_surface_triangles(run.model, run.particles)
    rho, wall = rays_from_axis(surface_samples(x, ptri), x, mem.triangles)
    inside_margin = np.min(wall - rho)
    m_out = outside_box(surface_samples(x, mem.triangles, 4), x, ptri)
    push = x[:npart, 0].max() - run.model.layout.X[:npart, 0].max()
    print(f"[ measured ] pressed particle: load {F:g} N, moved {push * 1e3:.2f} mm into the membrane; contact force on the particle "
          f"{-Fp[0]:.4f} N ({-Fp[0] / F - 1:+.1e}), on the membrane {Fm[0]:.4f} N (sum {np.abs(Fp + Fm).max():.1e} N), ring reactions "
          f"{-reaction[0]:.4f} N ({-reaction[0] / F - 1:+.1e}); couples touching {con.kernel.touching} "
          f"(node/membrane {st['touching_node_on_membrane']}, membrane/particle {st['touching_membrane_on_particle']}, edge-edge "
          f"{st['touching_edge_edge']}); smallest gap {min(gaps) * 1e3:.3f} mm of the {con.skin * 1e3:g} mm skin, particle samples "
          f"inside the membrane by >= {inside_margin * 1e3:.3f} mm, membrane samples outside the particle by >= {m_out.min() * 1e3:.3f} mm; "
          f"E_k/W {e['Ek'] / e['W']:.1e}")
    assert push > 2e-3  # the membrane gave way: it wraps the box
    assert st["crossed"] == 0 and min(gaps) > 0.5 * con.skin
    assert inside_margin > 0 and m_out.min() > 0
    assert np.abs(Fp + Fm).max() < 1e-12 * F
    assert -Fp[0] == pytest.approx(F, rel=1e-2)
    assert -reaction[0] == pytest.approx(F, rel=1e-2)
    assert st["touching_edge_edge"] > 0 and st["touching_node_on_membrane"] > 0


@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_a_particle_bouncing_off_the_membrane_conserves_energy(mu):
    run, bm, mem, con = make_scene(mu=mu, gap=0.5e-3)
    npart = bm.layout.n_nodes
    v0 = np.array([0.4, 0.0, 0.25 if mu else 0.0])  # oblique with friction
    v = np.zeros((run.solver.n_nodes, 3))
    v[:npart] = v0
    run.solver.set_velocity(v)
    run.solver.initialise()
    E0 = run.solver.energies()["E0"]
    res, gaps = [], []

    def watch(r):
        e = r.solver.energies()
        res.append((e["W"] + e["E0"] - e["Es"] - e["Ek"] - e["Edamp"] - e["Ef"]) / E0)
        gaps.append(con.kernel.stats()["min_distance"])

    run.execute([Stage("bounce", duration=0.03)], [Every(20, watch)], progress=False)
    vp = (bm.mass[:, None] * np.asarray(run.solver.v)[:npart]).sum(axis=0) / bm.mass.sum()
    e = run.solver.energies()
    Ek_p = 0.5 * bm.mass.sum() * vp @ vp
    print(f"[ measured ] bounce (mu {mu:g}): max |energy residual| / E0 = {np.abs(res).max():.1e}, particle velocity "
          f"{v0} -> {np.round(vp, 4)}, translational E_k of the particle after / before {Ek_p / E0:.3f}, E_f / E0 "
          f"{e['Ef'] / E0:.3f}, E_s (membrane + contact) / E0 {e['Es'] / E0:.3f}, smallest gap {min(gaps) * 1e3:.3f} mm, "
          f"{run.step} steps")
    assert vp[0] < -0.1 * v0[0]  # it came back
    assert max(np.abs(res)) < 1e-2
    assert con.kernel.stats()["crossed"] == 0 and min(gaps) > 0
    if mu:
        assert e["Ef"] > 1e-3 * E0


def test_contact_forces_are_minus_the_energy_gradient_and_have_no_resultant_or_moment():
    run, bm, mem, con = make_scene(damping=1500.0)
    particle_load(run, bm, [20.0, 0.0, 0.0])
    run.execute([Stage("press", duration=0.01)], [], progress=False)
    x = np.array(run.solver.x)
    k = con.kernel
    k.compute(x)
    f = k.node_forces()
    assert k.touching > 5
    # central differences on the nodes that carry contact forces
    rows = np.flatnonzero(np.abs(f).sum(axis=1) > 0)
    h, err = 1e-9, 0.0
    for n in rows:
        for i in range(3):
            xp, xm = x.copy(), x.copy()
            xp[n, i] += h
            xm[n, i] -= h
            fd = -(k.penalty_energy_at(xp) - k.penalty_energy_at(xm)) / (2 * h)
            err = max(err, abs(fd - f[n, i]))
    fmax = np.abs(f).max()
    resultant = np.abs(f.sum(axis=0)).max() / fmax
    moment = np.abs(np.cross(x, f).sum(axis=0)).max() / (fmax * R)
    print(f"[ measured ] contact forces vs -dU/dx (central, h = 1e-9 m, {len(rows)} nodes): {err / fmax:.1e} of max |f|; "
          f"resultant {resultant:.1e}, moment {moment:.1e}")
    assert err < 1e-6 * fmax and resultant < 1e-13 and moment < 1e-13


def test_one_and_two_threads_give_the_same_doubles():
    out = []
    for threads in (1, 2):
        run, bm, mem, con = make_scene(mu=0.5, gap=-0.3e-3, threads=threads)  # in the skin from the start
        particle_load(run, bm, [40.0, 0.0, 10.0])
        v = np.zeros((run.solver.n_nodes, 3))
        v[: bm.layout.n_nodes] = [0.5, 0.0, 0.3]
        run.solver.set_velocity(v)
        touching = []
        run.execute([Stage("slide", steps=200)], [Every(10, lambda r: touching.append(con.kernel.touching))], progress=False)
        e = run.solver.energies()
        out.append((np.array(run.solver.x), e["Es"], e["Ef"], max(touching)))
    _kernels.set_num_threads(2)
    print(f"[ measured ] threads: up to {out[0][3]} couples touching, E_f {out[0][2]:.3e} J; 1 vs 2 threads: positions bitwise "
          f"{'equal' if np.array_equal(out[0][0], out[1][0]) else 'DIFFERENT'}")
    assert out[0][3] > 5 and out[0][2] > 0
    assert np.array_equal(out[0][0], out[1][0]) and out[0][1:] == out[1][1:]


@pytest.mark.parametrize("p, penalty, E, T", [(2e4, 10.0, 1e7, 0.02), (1.6e6, 100.0, 4e8, 0.008)])
def test_under_confining_pressure_the_membrane_lies_on_the_particle_at_contact_pressure_p(p, penalty, E, T):
    """A 16-sided prism particle (longer than the membrane) in a membrane cylinder clamped at
    its ends, confining pressure p on the outside: the membrane is pressed onto the faces
    (hoop-wrinkled: no hoop stress), and on the flat part every membrane node carries its
    pressure load on the contact, |f_contact| = |f_pressure| (the nodes on particle faces,
    edges and vertices alike). Nothing crosses: membrane samples stay outside the prism. Also at
    the paper's largest confinement, 1.6 MPa, with the default penalty (and a stiffer grain)."""
    from fdem.geometry import polyhedra
    from fdem.physics.pressure import PressureLoad

    cfg = mm.membrane_config({"contact": {"friction": 0.3, "penalty": penalty}})
    Rm, Hm, rp = 0.025, 0.03, 0.0225
    th = 2 * np.pi * (np.arange(16) + 0.5) / 16
    pts = np.concatenate([np.c_[rp * np.cos(th), rp * np.sin(th), np.full(16, z)] for z in (-Hm / 2 - 0.005, Hm / 2 + 0.005)])
    pm = meshing.generate_polyhedra([polyhedra.hull_from_points(pts)], None, 0.02)
    bm = bulk.build_bulk_model(pm, 1, {**GRAIN, "E": E}, broken=False)
    model, mem = mm.attach_membrane(bm, mm.cylinder_membrane(Rm, Hm, -Hm / 2, n_theta=32, n_z=6), cfg)
    ptri = mm.particle_surface_triangles(model, pm)
    con = mm.build_membrane_contact(mem, ptri, model.layout.X, cfg)
    load = PressureLoad(mem.triangles, model.layout.X, p, ramp=0.25 * T)
    run = Run(model, [mem, con, load], time={"dt": 0.0, "safety": 0.8}, damping={"mass": 1500.0}, threads=1)
    rings = np.concatenate([mem.bottom, mem.top]).astype(np.int64)
    run.solver.set_prescribed((3 * rings[:, None] + np.arange(3)).ravel(), np.zeros(3 * len(rings)))
    gaps = []
    run.execute([Stage("confine", duration=T)], [Every(200, lambda r: gaps.append(con.kernel.stats()["min_distance"]))], progress=False)
    x = np.asarray(run.solver.x)
    fc, fp = con.kernel.node_forces(), load.kernel.node_forces()
    mid = mem.offset + np.concatenate([r * 32 + np.arange(32) for r in (2, 3, 4)])
    ratio = np.linalg.norm(fc[mid], axis=1) / np.linalg.norm(fp[mid], axis=1)
    st = con.kernel.stats()
    out = outside_box(surface_samples(x, mem.triangles, 4), x, ptri)
    e = run.solver.energies()
    print(f"[ measured ] confined membrane on a prism (p {p:g} Pa, K {con.penalty:.2e} Pa/m): smallest gap {min(gaps) * 1e3:.4f} mm "
          f"(p/K = {p / con.penalty * 1e3:.4f} mm; the membrane's tension presses harder on the prism's edges), {run.step} steps; |f_contact| / |f_pressure| of the {len(mid)} mid-height nodes "
          f"{ratio.min():.4f} .. {ratio.max():.4f}; touching node/membrane {st['touching_node_on_membrane']}, membrane/particle "
          f"{st['touching_membrane_on_particle']}, edge-edge {st['touching_edge_edge']}; membrane outside the prism by >= {out.min() * 1e3:.3f} mm; "
          f"wrinkled {np.mean(mem.kernel.state == 1):.2f} of the triangles; E_k/W {e['Ek'] / e['W']:.1e}")
    # friction 0.3: a node's tangential contact force keeps its stick history, which follows
    # the step (measured: max 1.0094 at the bounds' step, 1.0125 at the assembled one)
    assert np.all(np.abs(ratio - 1) < 1.5e-2)
    assert st["touching_membrane_on_particle"] > 32 and st["crossed"] == 0 and out.min() > 0
    assert min(gaps) > 0.5 * con.skin  # the transient of the ramp included


def test_broken_and_continuous_layouts_have_the_same_feature_edges():
    """A broken layout's surface is a triangle soup (every tet has its own nodes): its feature
    edges are found on coincident reference positions, so the flat faces' inner edges are not
    edge-edge primitives in either layout (the box's 12 edges are, split at the mesh nodes)."""
    counts = []
    for broken in (False, True):
        run, bm, mem, con = make_scene(broken=broken)
        run.solver.sync()
        st = con.kernel.stats()
        counts.append((st["feature_edges"], st["particle_triangles"]))
    print(f"[ measured ] feature edges / particle triangles: continuous {counts[0]}, broken {counts[1]}")
    assert counts[0] == counts[1]
    assert counts[0][0] < counts[0][1]  # far fewer feature edges than triangle edges


def test_the_default_penalty_does_not_cut_the_time_step_of_rock():
    """The paper's membrane (R = 150 mm, 5 mm edges, defaults) around a rock box meshed at 5 mm
    (E = 40 GPa, rho = 2700): the contact's omega^2 bound next to the rock's and the membrane's."""
    cfg = mm.membrane_config()
    mesh = mm.mesh_from_config(cfg, 0.15, 0.03)
    pm = meshing.generate_box((0.02, 0.02, 0.02), 5e-3, order=1, origin=(0.15 - 0.0215 - mm.contact_skin(cfg), -0.01, 0.005))
    rock = bulk.build_bulk_model(pm, 1, {"law": "neo-hookean", "E": 40e9, "nu": 0.2, "rho": 2700.0}, broken=False)
    model, mem = mm.attach_membrane(rock, mesh, cfg)
    con = mm.build_membrane_contact(mem, mm.particle_surface_triangles(model, pm), model.layout.X, cfg)
    w_rock, w_mem, w_con = rock.omega2(), mem.omega2(model.mass), con.omega2(model.mass)
    dt_all = model.stable_time_step(mem, con)
    K = mm.contact_penalty(cfg)
    print(f"[ measured ] defaults: K = {K:.3e} Pa/m (skin {mm.contact_skin(cfg) * 1e3:g} mm closes at {K * mm.contact_skin(cfg) / 1e6:.1f} MPa); "
          f"dt alone: rock {2 / math.sqrt(w_rock):.2e} s, membrane {2 / math.sqrt(w_mem):.2e} s, contact {2 / math.sqrt(w_con):.2e} s; "
          f"rock + membrane + contact {dt_all:.3e} s = {dt_all / (2 / math.sqrt(w_rock)):.4f} x the rock's")
    # the thin end rows (1 mm, at the clamped rings) have light nodes: 2.4 % (1.2 % with rows of equal height)
    assert dt_all > 0.97 * 2 / math.sqrt(w_rock)
