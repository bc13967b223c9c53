"""Checks of issue 3 on meshes: the effective modulus of Eq. (3) on a layered column and on an
unstructured cube (penalty factor alpha = 2, 5, 20, 100), and bars pulled apart slowly: fracture
dissipation against G_IC times the broken area, and the energy balance. The element-level
checks (traction-separation and energy in modes I/II/mixed, onset envelope, unload/reload,
compression and residual friction) are C++ tests: cpp_kernels/tests/cohesive/test_elements.cpp.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from fdem import _kernels
from fdem.physics.cohesive import COHESIVE
from fdem.physics.term import kernel_params
from fdem.experiments import effective_modulus
from fdem.geometry import meshing
from fdem.physics import bulk as model

MAT = {"law": "neo-hookean", "E": 40e9, "nu": 0.2, "rho": 2700.0}
COH = {**COHESIVE.defaults(), "enabled": True, "ft_cov": 0.0}


layered_box = effective_modulus.layered_box
plane_nodes = effective_modulus.plane_nodes


@pytest.mark.parametrize("alpha", [2.0, 5.0, 20.0])
def test_eq3_effective_modulus_of_a_column_with_cies_l_e_apart(alpha):
    """Eq. (3) is the series of bulk layers of thickness l_e and interface springs k_n: measured
    over a gauge of whole periods (interface to interface), away from the platens."""
    le, N = 0.01, 8
    pm, planes = layered_box([le, le, N * le], [1, 1, N])
    bm, cm = model.build_breakable_model(pm, 1, MAT, {**COH, "alpha": alpha, "l_e": le}, keep=planes)
    assert cm.n_cie == 2 * (N - 1)             # two triangles per interface plane
    gauge = (plane_nodes(bm, le, True), plane_nodes(bm, (N - 1) * le, True))
    r = effective_modulus.compress(bm, cm, strain=1e-4, gauge=gauge)
    eq3 = MAT["E"] / (1 + MAT["E"] / (cm.kn * le))
    print(f"[ measured ] column alpha {alpha:g}: E_gauge / E_Eq3 - 1 = {r.E_gauge / eq3 - 1:+.2e} "
          f"(E_eff/E = {r.E_gauge / MAT['E']:.4f}, Eq. 3 {eq3 / MAT['E']:.4f}; converged to {r.drift:.1e})")
    assert abs(r.E_gauge / eq3 - 1) < 0.03
    assert r.drift < 1e-3
    # the interfaces do soften the column: the check can fail
    assert r.E_gauge < MAT["E"] * (1 - 0.5 / (1 + alpha))


def test_unstructured_cube_effective_modulus_fits_one_constant_c():
    """E_eff/E = 1/(1 + c/alpha) with one c for alpha in {2, 5, 20, 100} (P1, CIEs on every
    interior facet); Eq. (3) with l_e = mean edge length would be c = 1."""
    pm = meshing.generate_box([0.05, 0.05, 0.05], 0.01, order=1)
    alphas = np.array([2.0, 5.0, 20.0, 100.0])
    ratio = []
    for alpha in alphas:
        bm, cm = model.build_breakable_model(pm, 1, MAT, {**COH, "alpha": alpha})
        r = effective_modulus.compress(bm, cm, strain=1e-4)
        assert r.drift < 3e-3
        ratio.append(r.E_eff / MAT["E"])
    ratio = np.array(ratio)
    c = minimize_scalar(lambda c: np.sum((1 / (1 + c / alphas) / ratio - 1) ** 2), bounds=(0.01, 100),
                        method="bounded").x
    err = 1 / (1 + c / alphas) / ratio - 1
    print(f"[ measured ] cube of {bm.n_cells} P1 tets, {cm.n_cie} CIEs, l_e = {cm.l_e:.4f} m: c = {c:.3f}; "
          f"E_eff/E = {np.round(ratio, 4).tolist()}; fit errors {np.round(100 * err, 2).tolist()} %")
    assert np.abs(err).max() < 0.02
    assert 1.0 < c < 6.0   # more interfaces per unit length than Eq. (3)'s one per l_e


def _pull(bm, cm, v, after_break, max_steps, axis=0):
    """Pull the two end faces along `axis` apart at +-v (axial dofs only, lateral free) until
    `after_break` seconds after the first CIE removal. Returns the solver and the worst energy
    residual / W seen."""
    X = bm.layout.X
    solver = model.make_solver(bm, 0.8 * bm.stable_time_step(cm), cm)
    lo = np.flatnonzero(X[:, axis] < X[:, axis].min() + 1e-9)
    hi = np.flatnonzero(X[:, axis] > X[:, axis].max() - 1e-9)
    solver.set_prescribed(np.concatenate([3 * lo + axis, 3 * hi + axis]).astype(np.int64),
                          np.concatenate([np.full(len(lo), -v), np.full(len(hi), v)]))
    solver.initialise()
    worst, t_break = 0.0, None
    while solver.steps_done < max_steps:
        solver.advance(500)
        e = solver.energies()
        gap = e["W"] + e["E0"] - e["Es"] - e["Ek"] - e["Ed"] - e["Ef"] - e["Edamp"]
        worst = max(worst, abs(gap) / e["W"])
        if t_break is None and cm.elements.n_broken:
            t_break = solver.time
        if t_break is not None and solver.time > t_break + after_break:
            break
    assert t_break is not None, "the bar did not break"
    return solver, worst


def pieces(bm, cm, broken):
    """Number of pieces: tets connected through shared nodes or through the CIEs still in place
    (a graph on cells + nodes)."""
    nc, nn = bm.n_cells, bm.layout.n_nodes
    cn = bm.layout.cell_nodes
    rows = [np.repeat(np.arange(nc), cn.shape[1]), cm.cells[~broken.astype(bool), 0]]
    cols = [nc + cn.ravel(), cm.cells[~broken.astype(bool), 1]]
    r, c = np.concatenate(rows), np.concatenate(cols)
    g = coo_matrix((np.ones(len(r)), (r, c)), shape=(nc + nn, nc + nn))
    return connected_components(g, directed=False)[0]


def test_layered_bar_breaks_through_its_weak_section_dissipating_gic_times_the_area():
    """A bar with CIEs on its cross-sections only (2 x 2 cuboids per layer, 10 layers), the middle
    section 10 % weaker: pulled apart slowly it breaks there in pure mode I, E_d = G_IC A."""
    lengths, N = (0.02, 0.02, 0.1), 10
    pm, planes = layered_box(lengths, [2, 2, N])
    bm, cm = model.build_breakable_model(pm, 1, MAT, {**COH, "alpha": 50.0}, keep=planes)
    nodes = np.asarray(cm.elements.nodes)
    X = bm.layout.X
    weak = np.abs(X[nodes[:, 0, :3], 2].mean(axis=1) - 0.05) < 1e-9
    assert weak.sum() == 8
    ft = np.where(weak, 0.9 * 11e6, 11e6)
    phi = math.radians(50)
    c = np.asarray(_kernels.cohesive.cohesion_from_ft(ft, phi, 15.0))
    n = cm.n_cie
    shared = kernel_params(_kernels.cohesive.Params(), kn=cm.kn, ks=cm.ks, tan_phi_i=math.tan(phi),
                           tan_phi_f=math.tan(math.radians(30)), beta=1.0, eta=2.0)
    elements = _kernels.cohesive.Elements(nodes, X, shared, ft=ft, c=c, GIc=np.full(n, 100.0), GIIc=np.full(n, 500.0))
    cm = dataclasses.replace(cm, elements=elements, ft=ft, c=c)
    solver, worst = _pull(bm, cm, v=0.01, after_break=2e-4, max_steps=200_000, axis=2)
    c_ = cm.elements
    e = solver.energies()
    broken = np.asarray(c_.broken).astype(bool)
    A = c_.broken_area
    print(f"[ measured ] layered bar: {broken.sum()} CIEs broken (area {A:.3e} m^2 = the section "
          f"{lengths[0] * lengths[1]:.1e}); E_d/(G_IC A) - 1 = {e['Ed'] / (100 * A) - 1:+.2e}; "
          f"max |balance|/W = {worst:.1e}")
    assert np.array_equal(broken, weak)                       # through the weak section only
    assert A == pytest.approx(lengths[0] * lengths[1], rel=1e-12)
    assert pieces(bm, cm, broken) == 2
    assert abs(e["Ed"] / (100 * A) - 1) < 0.01
    assert worst < 0.01


def test_unstructured_bar_breaks_into_two_pieces_with_energy_balance():
    """CIEs on every interior facet, lognormal strengths: the bar breaks through one section
    (two pieces). The crack runs over inclined facets that open in mixed mode, so E_d exceeds
    G_IC times the broken area; the facets that broke in mode I dissipated G_IC per area."""
    pm = meshing.generate_box([0.1, 0.02, 0.02], 0.01, order=1)
    bm, cm = model.build_breakable_model(pm, 1, MAT, {**COH, "alpha": 50.0, "ft_cov": 0.1}, seed=3)
    solver, worst = _pull(bm, cm, v=0.01, after_break=3e-4, max_steps=100_000)
    c = cm.elements
    e = solver.energies()
    broken = np.asarray(c.broken).astype(bool)
    A = c.broken_area
    fe = np.asarray(c.fracture_energy)
    B_mix = np.asarray(c.mode_mix)
    mode_one = broken & (B_mix.max(axis=1) < 0.05)
    ratio_one = fe[mode_one].sum() / (100 * np.asarray(c.area)[mode_one].sum())
    n_pieces = pieces(bm, cm, broken)
    print(f"[ measured ] unstructured bar ({bm.n_cells} P1 tets): {broken.sum()} CIEs broken, area "
          f"{A:.3e} m^2 (section 4.0e-04); E_d/(G_IC A_broken) = {e['Ed'] / (100 * A):.3f}, E_d/(G_IC A_section) = "
          f"{e['Ed'] / (100 * 4e-4):.3f}; mode-I facets E_d/(G_IC A) = {ratio_one:.4f}; "
          f"E_d of unbroken CIEs {100 * (1 - fe[broken].sum() / e['Ed']):.1f} % of E_d; max |balance|/W = {worst:.1e}")
    assert n_pieces == 2
    assert worst < 0.01
    assert 1.0 < e["Ed"] / (100 * A) < 5.0        # between G_IC and G_IIC per area
    assert mode_one.sum() > 0 and abs(ratio_one - 1) < 0.02
