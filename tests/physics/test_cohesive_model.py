"""The cohesive interface elements on the Python side: strengths (lognormal sampler), Eq. (3)-(5)
helpers, building CIEs from the facet tables (broken and mixed layouts), the stable time step
with CIEs, thread determinism, configuration errors, and a `fdem breakage` run end to end."""

import csv
import json
import math

import dense_system
import meshio
import numpy as np
import pytest

from fdem import _kernels, cli
from fdem.physics import cohesive
from fdem.geometry import meshing
from fdem.physics import bulk as model
from fdem.fem import dolfinx_backend as B
from fdem.errors import ConfigError
from fdem.physics.cohesive import COHESIVE

MAT = {"law": "neo-hookean", "E": 40e9, "nu": 0.2, "rho": 2700.0}
COH = {**COHESIVE.defaults(), "enabled": True}


@pytest.mark.parametrize("mean, cov", [(11e6, 0.1), (11e6, 0.3), (1.0, 0.5)])
def test_lognormal_sampler_mean_cov_and_seeds(mean, cov):
    x = cohesive.sample_strengths(mean, cov, 100_000, seed=42)
    m, s = x.mean(), x.std(ddof=1)
    print(f"[ measured ] lognormal mean {mean:g}, CoV {cov}: sample mean/mean - 1 = {m / mean - 1:+.2e}, "
          f"CoV/CoV - 1 = {s / m / cov - 1:+.2e}")
    assert abs(m / mean - 1) < 0.02
    assert abs(s / m / cov - 1) < 0.02
    assert (x > 0).all()
    # log x is normal with the right parameters
    s2 = math.log1p(cov * cov)
    assert abs(np.log(x).std() / math.sqrt(s2) - 1) < 0.02
    assert np.array_equal(x, cohesive.sample_strengths(mean, cov, 100_000, seed=42))   # same seed
    assert not np.array_equal(x, cohesive.sample_strengths(mean, cov, 100_000, seed=43))
    # a prefix of a longer draw is the shorter draw (sequential generator)
    assert np.array_equal(x[:1000], cohesive.sample_strengths(mean, cov, 1000, seed=42))


def test_lognormal_sampler_edge_cases_and_errors():
    assert np.array_equal(cohesive.sample_strengths(5.0, 0.0, 7, 1), np.full(7, 5.0))
    assert cohesive.sample_strengths(5.0, 0.2, 0, 1).shape == (0,)
    with pytest.raises(ConfigError, match="mean must be finite and > 0"):
        cohesive.sample_strengths(-1.0, 0.2, 10, 1)
    with pytest.raises(ConfigError, match="coefficient of variation must be finite and >= 0"):
        cohesive.sample_strengths(1.0, -0.1, 10, 1)


def test_penalty_stiffness_and_eq3():
    kn, ks = cohesive.penalty_stiffness(40e9, 0.2, 50.0, 0.01)
    assert kn == pytest.approx(50 * 40e9 / 0.01) and ks == pytest.approx(50 * 40e9 / 2.4 / 0.01)
    assert cohesive.effective_modulus_eq3(40e9, kn, 0.01) == pytest.approx(40e9 / (1 + 1 / 50))
    with pytest.raises(ConfigError, match="alpha"):
        cohesive.penalty_stiffness(40e9, 0.2, 0.0, 0.01)
    with pytest.raises(ConfigError, match="alpha"):
        cohesive.penalty_stiffness(40e9, 0.2, -5.0, 0.01)


@pytest.fixture(scope="module")
def sphere_p2():
    return meshing.generate_sphere(0.06, 0.02, order=2)


def test_breakable_sphere_has_one_cie_per_interior_facet_with_the_papers_parameters(sphere_p2):
    bm, cm = model.build_breakable_model(sphere_p2, 2, MAT, COH, seed=5)
    dg = B.node_layout(sphere_p2.mesh, 2, True)
    tables = B.facet_tables(sphere_p2.mesh, dg, sphere_p2.particle_of_cell)
    assert cm.n_cie == tables.n_cie and cm.elements.nfn == 6
    assert bm.bulk.nodes_unique  # all breakable: the broken layout, fused solver path
    X = bm.layout.X
    nodes = np.asarray(cm.elements.nodes)
    assert np.abs(X[nodes[:, 0]] - X[nodes[:, 1]]).max() < 1e-12
    # l_e = mean edge length of the tets; Eq. (4)-(5)
    i, j = np.triu_indices(4, 1)
    x = X[bm.layout.cell_nodes[:, :4]]
    assert cm.l_e == pytest.approx(np.linalg.norm(x[:, i] - x[:, j], axis=2).mean())
    assert cm.kn == pytest.approx(50 * 40e9 / cm.l_e) and cm.ks == pytest.approx(cm.kn / 2.4)
    # strengths: lognormal f_t, c from the paper's relation per CIE (scales with f_t)
    phi = math.radians(50)
    assert np.allclose(cm.c, 15 * cm.ft * (1 - math.sin(phi)) / (2 * math.cos(phi)))
    assert np.array_equal(np.asarray(cm.elements.ft), cm.ft)
    _, again = model.build_breakable_model(sphere_p2, 2, MAT, COH, seed=5)
    assert np.array_equal(again.ft, cm.ft)
    # facet areas add up: every interior facet twice over the tets' faces
    assert np.asarray(cm.elements.area).sum() > 0
    # an explicit c is one value for all
    _, fixed = model.build_breakable_model(sphere_p2, 2, MAT, {**COH, "c": 25e6}, seed=5)
    assert np.all(fixed.c == 25e6)


def test_mixed_layout_unbreakable_particle_is_continuous_and_carries_no_cie(tmp_path):
    boxes = [((0, 0, 0), (0.02, 0.02, 0.02)), ((0.03, 0, 0), (0.02, 0.02, 0.02))]
    pm = meshing.generate_boxes(boxes, 0.006, order=1)
    bm, cm = model.build_breakable_model(pm, 1, MAT, {**COH, "breakable": "0"})
    dg = B.node_layout(pm.mesh, 1, True)
    tables = B.facet_tables(pm.mesh, dg, pm.particle_of_cell)
    assert cm.n_cie == int((tables.cie_particle == 0).sum()) > 0
    assert (pm.particle_of_cell[cm.cells] == 0).all()
    # particle 1 has the node count of the continuous space on it
    cg = B.node_layout(pm.mesh, 1, False)
    cells1 = np.flatnonzero(pm.particle_of_cell == 1)
    nodes1 = np.unique(bm.layout.cell_nodes[cells1])
    assert len(nodes1) == len(np.unique(cg.cell_nodes[cells1])) < 4 * len(cells1)
    cells0 = np.flatnonzero(pm.particle_of_cell == 0)
    assert len(np.unique(bm.layout.cell_nodes[cells0])) == 4 * len(cells0)   # broken
    assert not bm.bulk.nodes_unique
    assert bm.mass.sum() == pytest.approx(2700 * 2 * 0.02**3, rel=1e-12)    # the merge keeps the mass
    # an affine motion: no separation, no CIE force; the inner nodes of the continuous particle
    # are in equilibrium
    F = np.array([[1.001, 0.0005, 0], [0, 0.999, 0], [0.0002, 0, 1.0]])
    X = bm.layout.X
    x = X @ F.T
    scale = 40e9 * 1e-3 * 0.006**2  # E * strain * element face
    e = cm.elements.copy()
    e.update(x, 0.0)
    assert np.abs(e.forces()).max() < 1e-9 * scale
    f = bm.bulk.internal_force(x)
    inside = ((X[:, 0] > 0.0301) & (X[:, 0] < 0.0499) & (X[:, 1] > 1e-4) & (X[:, 1] < 0.0199)
              & (X[:, 2] > 1e-4) & (X[:, 2] < 0.0199))
    inner = np.intersect1d(np.flatnonzero(inside), nodes1)
    assert len(inner) > 0
    assert np.abs(f[inner]).max() < 1e-9 * scale
    assert np.abs(f[nodes1]).max() > 1e-3 * scale   # the boundary nodes do feel the stress
    # a short run on the mixed (gathered) solver path closes its energy balance
    solver = model.make_solver(bm, 0.8 * bm.stable_time_step(cm), cm)
    v0 = np.zeros_like(X)
    v0[:, 0] = 0.5 * np.sin(math.pi * X[:, 1] / 0.02)
    solver.set_velocity(v0)
    solver.initialise()
    solver.advance(2000)
    en = solver.energies()
    gap = en["W"] + en["E0"] - en["Es"] - en["Ek"] - en["Ed"] - en["Ef"] - en["Edamp"]
    assert abs(gap) < 1e-3 * en["E0"]
    assert en["terms"]["cohesive"]["stored"] > 0


def test_stable_time_step_bound_is_above_the_true_highest_frequency():
    """omega_max^2 of M^-1 (K_bulk + K_cie) from the dense linearised system of a small broken
    box, against BulkModel.stable_time_step's bound; the single-spring estimate is
    printed: it is too small because a node carries several interface springs."""
    pm = meshing.generate_box([0.02, 0.02, 0.02], 0.012, order=1)
    bm, cm = model.build_breakable_model(pm, 1, MAT, {**COH, "ft_cov": 0.0})
    exact = dense_system.largest_eigenvalue(dense_system.stiffness(bm, cm), bm.mass)
    dt = bm.stable_time_step(cm)
    dt_exact = 2 / math.sqrt(exact)
    dt_single = 2 / math.sqrt(bm.omega2_elements.max() + cm.elements.omega2_single_spring(bm.mass))
    print(f"[ measured ] {bm.n_cells} P1 tets, alpha 50: dt bound / dt exact = {dt / dt_exact:.3f}; "
          f"single-spring dt_CIE / dt exact = {dt_single / dt_exact:.3f}")
    assert dt <= dt_exact
    assert dt > 0.7 * dt_exact  # and not wastefully small
    assert dt_single > dt_exact  # the single-spring formula alone would be unstable here


def test_breakable_run_is_bitwise_identical_on_1_and_2_threads(sphere_p2):
    bm, cm = model.build_breakable_model(sphere_p2, 2, MAT, {**COH, "alpha": 20.0}, seed=2)
    X = bm.layout.X
    states = []
    for threads in (1, 2):
        _kernels.set_num_threads(threads)
        run_cm = cm.copy()  # a fresh CIE state for each run
        solver = model.make_solver(bm, 0.8 * bm.stable_time_step(run_cm), run_cm)
        v0 = np.zeros_like(X)
        v0[:, 2] = 8.0 * X[:, 2] / 0.03   # a violent stretch: CIEs soften and break
        solver.set_velocity(v0)
        solver.initialise()
        solver.advance(600)
        c = run_cm.elements
        states.append((np.array(solver.x), np.array(c.fracture_energy), np.array(c.broken), solver.energies()))
    _kernels.set_num_threads(2)
    (x1, e1, b1, en1), (x2, e2, b2, en2) = states
    assert b1.sum() > 0 and e1.sum() > 0
    assert np.array_equal(x1, x2) and np.array_equal(e1, e2) and np.array_equal(b1, b2)
    assert en1 == en2


def test_cell_numbering_keeps_each_facets_strength_and_the_physics_up_to_the_order_of_the_sums(sphere_p2):
    # cohesive.numbering = "cell" sorts the CIEs by their cells (a faster gather): the CIE on a
    # facet has the same strength in both numberings, and a short violent stretch (CIEs soften and break)
    # gives the same displacements to round-off (the per-node sums only run in another order)
    out = {}
    for order in ("facet", "cell"):
        bm, cm = model.build_breakable_model(sphere_p2, 2, MAT, {**COH, "alpha": 20.0, "numbering": order}, seed=2)
        solver = model.make_solver(bm, 0.8 * bm.stable_time_step(cm), cm)
        v0 = np.zeros_like(bm.layout.X)
        v0[:, 2] = 8.0 * bm.layout.X[:, 2] / 0.03
        solver.set_velocity(v0)
        solver.initialise()
        solver.advance(200)
        key = [tuple(c) for c in cm.cells]
        out[order] = (key, dict(zip(key, cm.ft)), np.array(solver.x) - bm.layout.X, float(np.max(cm.elements.damage)))
    (key_f, ft_f, u_f, d_f), (key_c, ft_c, u_c, d_c) = out["facet"], out["cell"]
    assert key_c != key_f and sorted(key_c) == sorted(key_f) and key_c == sorted(key_c)
    assert all(ft_c[k] == ft_f[k] for k in key_f)
    err = np.abs(u_c - u_f).max() / np.abs(u_f).max()
    print(f"[ measured ] facet vs cell numbering after 200 steps: max |u_cell - u_facet| / max |u| = {err:.1e}, "
          f"largest damage {d_f:.3f} / {d_c:.3f}")
    assert d_f > 0.0 and abs(d_c - d_f) < 1e-9
    assert err < 1e-10


FAST = ["--set", "mesh.h=0.03", "--set", "mesh.order=1", "--set", "time.duration=1e-5", "--no-progress"]


@pytest.mark.parametrize("setting, message", [
    ("cohesive.alpha=0", "cohesive.alpha must be positive"),
    ("cohesive.alpha=-2", "cohesive.alpha must be positive"),
    ("cohesive.ft_mean=-1e6", "cohesive.ft_mean must be positive"),
    ("cohesive.ft_cov=-0.1", "cohesive.ft_cov must be >= 0"),
    ("cohesive.GIc=0", "cohesive.GIc must be positive"),
    ("cohesive.GIIc=-5", "cohesive.GIIc must be positive"),
    ("cohesive.c=-1", "cohesive.c must be >= 0"),
    ("cohesive.phi_i_deg=95", "cohesive.phi_i_deg must lie in [0, 90)"),
    ("cohesive.beta=0", "cohesive.beta must be positive"),
    ("cohesive.mixed_mode=cubic", "cohesive.mixed_mode must be"),
    ("cohesive.breakable=left", "cohesive.breakable must be"),
    ("cohesive.breakable='3'", "cohesive.breakable: particle 3 does not exist"),
    ("cohesive.fc_over_ft=2", "must exceed f_t tan(phi_i)"),
    ("cohesive.alphaa=5", "unknown config key 'cohesive.alphaa'"),
    ("mesh.layout=continuous", "cohesive.enabled = true needs mesh.layout = 'broken'"),
    ("cohesive.GIc=1e-3", "snap-back"),
])
def test_bad_cohesive_setting_gives_one_clear_error(tmp_path, capsys, setting, message):
    out = tmp_path / "out"
    code = cli.main(["breakage", *FAST, "--set", setting, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err
    assert err.count("error") == 1
    assert not (out / "summary.json").exists()


def test_breakage_run_writes_history_with_fracture_terms(tmp_path):
    out = tmp_path / "run"
    code = cli.main(["breakage", "--set", "mesh.shape=box", "--set", "mesh.lengths=[0.04,0.02,0.02]",
                     "--set", "mesh.h=0.01", "--set", "mesh.order=1", "--set", "cohesive.alpha=20",
                     "--set", "boundary.top.velocity=[0,0,2.0]", "--set", "boundary.top.until=1.0",
                     "--set", "time.duration=6e-5", "--set", "output.field_interval=3e-5",
                     "--no-progress", "--out", str(out), "--seed", "3"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader((out / "history.csv").open()))
    assert {"Ed_J", "Ef_J", "Es_cie_J", "broken_cie", "broken_fraction", "broken_area_m2"} <= set(rows[0])
    assert summary["command"] == "breakage" and summary["n_cie"] > 0
    # pulled apart at 2 m/s: the box breaks, and the balance includes the fracture energy
    assert summary["broken_cie"] > 0 and summary["Ed_J"] > 0
    assert abs(summary["energy_residual"]) < 1e-2 and summary["energy_residual_max"] < 1e-2
    m = meshio.read(sorted((out / "fields").glob("*.vtu"))[-1])
    assert m.cell_data["cie_damage"][0].max() == 1.0
    assert m.cell_data["broken_faces"][0].sum() == 2 * summary["broken_cie"]
    assert "[cohesive]" in (out / "config.toml").read_text()


def _separate_cies(n):
    """n P1 CIEs on separate unit triangles (nodes 6i..6i+2 face A, 6i+3..6i+5 face B)."""
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    X = np.vstack([tri + [2.0 * i, 0.0, 0.0] for i in range(n) for _ in (0, 1)])
    nodes = np.arange(6 * n).reshape(n, 2, 3)
    return X, nodes


@pytest.mark.parametrize("scaling", ["none", "hillerborg"])
def test_high_scatter_strengths_run_truncated_or_with_scaled_fracture_energies(scaling):
    # CoV 0.8 at alpha = 5: the upper tail of the lognormal would snap back with the same G for all
    params = {**COH, "ft_cov": 0.8, "alpha": 5.0, "energy_scaling": scaling}
    kn, ks = cohesive.penalty_stiffness(MAT["E"], MAT["nu"], params["alpha"], 0.01)
    ft0 = cohesive.sample_strengths(params["ft_mean"], params["ft_cov"], 20000, 3)
    ft, c, GIc, GIIc, truncated = cohesive.fracture_energies(ft0, params, kn, ks)
    assert np.all(2 * GIc > ft ** 2 / kn) and np.all(2 * GIIc > c ** 2 / ks)  # no CIE snaps back
    if scaling == "none":
        over = ft != ft0
        assert truncated == over.sum() > 0 and np.array_equal(ft[~over], ft0[~over])
        assert np.all(ft[over] == ft[over][0]) and np.all(ft0[over] > ft[over][0])  # one cap, above every kept draw
        assert ft[over][0] >= ft[~over].max() and np.all(GIc == params["GIc"])
        print(f"[ measured ] CoV 0.8, alpha 5: {truncated} of {len(ft)} strengths truncated at {ft[over][0] / 1e6:.2f} MPa "
              f"(mean {params['ft_mean'] / 1e6:g} MPa)")
    else:
        assert truncated == 0 and np.array_equal(ft, ft0)
        assert np.allclose(GIc / ft ** 2, params["GIc"] / params["ft_mean"] ** 2, rtol=1e-12)  # E G / f_t^2 the same
        assert np.allclose(GIIc / c ** 2, GIIc[0] / c[0] ** 2, rtol=1e-12)
    # the elements of such a draw build (the C++ law refuses any CIE that would snap back)
    X, nodes = _separate_cies(2000)
    m = cohesive.build_cohesive(X, nodes, np.zeros((2000, 2), dtype=np.int32), MAT, params, 3, 0.01)
    assert (m.truncated > 0) == (scaling == "none") and m.n_cie == 2000
    with pytest.raises(ConfigError, match="snap-back"):  # the mean itself beyond the limit stays a config error
        cohesive.build_cohesive(X[:6], nodes[:1], np.zeros((1, 2), dtype=np.int32), MAT,
                                {**params, "ft_cov": 0.0, "GIc": 0.5 * params["ft_mean"] ** 2 / kn}, 3, 0.01)


def test_cie_state_records_carry_damage_removal_and_energies_to_other_cies():
    """MPI migration (docs/parallel.md): a CIE's state leaves one Elements object as a fixed-size
    record and continues in another; bad records are refused."""
    X, nodes = _separate_cies(4)
    params = {**COH, "ft_mean": 1e6, "ft_cov": 0.0, "GIc": 10.0, "GIIc": 50.0}
    a = cohesive.build_cohesive(X, nodes, np.zeros((4, 2), dtype=np.int32), MAT, params, 3, 0.01).elements
    b = cohesive.build_cohesive(X, nodes, np.zeros((4, 2), dtype=np.int32), MAT, params, 3, 0.01).elements
    x = X.copy()
    for k, s in enumerate((1e-5, 1e-3)):  # open CIE 1 into softening (delta_f = 2 G_IC / f_t = 2e-5 m), CIE 3 until removed
        for t in range(1, 40):
            x[nodes[2 * k + 1, 1], 2] = X[nodes[2 * k + 1, 1], 2] + s * t / 39
            a.update(x.ravel(), 0.0)
    dmg = np.asarray(a.damage)
    assert 0 < dmg[1].max() < 1 and a.broken[3] == 1 and a.broken[[0, 1, 2]].sum() == 0
    rec = a.pack_records(np.array([3, 1], dtype=np.int32))
    assert len(rec) == 2 * a.record_bytes
    b.unpack_records(rec, np.array([0, 2], dtype=np.int32))
    np.testing.assert_array_equal(np.asarray(b.damage)[[0, 2]], dmg[[3, 1]])
    assert b.broken.tolist() == [1, 0, 0, 0] and b.free_face[0].tolist() == a.free_face[3].tolist() == [1, 1]
    for f in ("fracture_energy", "psi", "break_time", "friction_energy"):
        np.testing.assert_array_equal(np.asarray(getattr(b, f))[[0, 2]], np.asarray(getattr(a, f))[[3, 1]], err_msg=f)
    assert a.fracture_dissipation() > 0 and b.fracture_dissipation() == pytest.approx(a.fracture_dissipation(), rel=1e-15)
    with pytest.raises(ValueError, match="bytes of records"):
        b.unpack_records(rec[:-1], np.array([0, 2], dtype=np.int32))
    with pytest.raises(ValueError, match="no CIE 7"):
        b.unpack_records(rec, np.array([0, 7], dtype=np.int32))


def test_an_mpi_ranks_share_without_cies_still_installs_an_empty_cohesive_term():
    """A rank whose particles have no CIEs keeps a cohesive term (an Elements of 0 CIEs): a
    migration may bring it CIEs, and the solver's term list must not change (docs/parallel.md)."""
    from types import SimpleNamespace

    X, nodes = _separate_cies(4)
    whole = cohesive.build_cohesive(X, nodes, np.zeros((4, 2), dtype=np.int32), MAT, COH, 3, 0.01)
    mine = whole.distribute(SimpleNamespace(cell_owner=np.array([0], dtype=np.int32), rank=0, cohesive=None))
    none = whole.distribute(SimpleNamespace(cell_owner=np.array([0], dtype=np.int32), rank=1, cohesive=None))
    assert mine.n_cie == 4 and mine.kernel is mine.elements
    assert none.n_cie == 0 and none.kernel is none.elements and none.elements.n_cie == 0
    assert none.elements.pack_records(np.zeros(0, dtype=np.int32)) == b"" and none.elements.n_broken == 0
    assert whole.kernel is whole.elements  # one process: the whole model's
