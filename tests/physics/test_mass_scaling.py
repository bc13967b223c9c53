"""Selective mass scaling (fdem.physics.bulk.with_mass_scaling), used by the packing and triaxial runs: after
scaling no element bound omega_e^2 exceeds the cap, the nodal masses gain exactly the added
element masses, and the assembled system's highest frequency (dense eigen-solve of M^-1 K, K by
central differences of the C++ internal force) stays below the cap (Irons' theorem) while it
was above it before: the critical step grows by the factor the cap promises."""
import dense_system
import numpy as np
import pytest

from fdem.errors import ConfigError
from fdem.geometry import meshing, polyhedra
from fdem.physics.bulk import build_bulk_model, with_mass_scaling

MATERIAL = {"law": "neo-hookean", "E": 1e7, "nu": 0.2, "rho": 2700.0}


@pytest.fixture(scope="module")
def hull_model():
    # one coarse hull mesh, as the packing meshes them: a few slivers set its step
    hull = polyhedra.random_hulls([0.015], np.random.default_rng(4))[0]
    particles = meshing.generate_polyhedra([hull], [(np.eye(3), np.zeros(3))], 1.0, order=1, h_relative=True)
    return build_bulk_model(particles, 1, MATERIAL, broken=False)


def highest_omega2(model, mass):
    return dense_system.largest_eigenvalue(dense_system.stiffness(model, eps=1e-9), mass)


def test_no_element_above_the_cap_and_the_mass_added_is_the_element_masses(hull_model):
    m0 = hull_model
    cap = float(np.quantile(m0.omega2_elements, 0.5))
    m1, added = with_mass_scaling(m0, cap)
    assert m1.omega2_elements.max() <= cap * (1 + 1e-12)
    kept = m0.omega2_elements <= cap
    assert np.array_equal(m1.omega2_elements[kept], m0.omega2_elements[kept])  # the others untouched
    extra = float((m1.element_mass - m0.element_mass).sum())
    assert extra > 0
    assert m1.mass.sum() - m0.mass.sum() == pytest.approx(extra, rel=1e-12)
    assert added == pytest.approx(extra / m0.mass.sum(), rel=1e-12)


def test_assembled_highest_frequency_drops_below_the_cap(hull_model):
    m0 = hull_model
    w2_before = highest_omega2(m0, m0.mass)
    cap = float(np.quantile(m0.omega2_elements, 0.5))
    assert w2_before > cap  # the slivers do set the step
    assert w2_before <= m0.omega2_elements.max() * (1 + 1e-6)  # Irons' bound holds before
    m1, _ = with_mass_scaling(m0, cap)
    w2_after = highest_omega2(m1, m1.mass)
    assert w2_after <= cap * (1 + 1e-6)
    print(f"[measured] {m0.n_cells} tets: omega_max^2 {w2_before:.3e} -> {w2_after:.3e} 1/s^2 (cap {cap:.3e}); "
          f"critical step x{np.sqrt(w2_before / w2_after):.2f}")


def test_bad_cap_is_refused(hull_model):
    with pytest.raises(ConfigError, match="positive"):
        with_mass_scaling(hull_model, 0.0)


def test_a_broken_layout_with_cies_and_contact_gets_a_longer_step_from_the_scaled_slivers():
    """Five particles of the committed tiny sample meshed at 8 mm, a CIE on every interior facet
    and contact (the triaxial test's model): scaling the top 1 % of the element bounds caps them,
    adds exactly the added element masses (about 0.1 %), and the assembled highest frequency
    (bulk + CIE springs + contact faces, fdem.run.time_step) falls, because the slivers' own
    nodes set it."""
    from pathlib import Path

    from fdem.physics import bulk as bulk_mod
    from fdem.physics import contact as contact_mod
    from fdem.physics.cohesive import COHESIVE
    from fdem.run import time_step
    from fdem.samples import sample as sample_mod

    smp = sample_mod.load(Path(__file__).resolve().parents[1] / "data" / "tiny_sample")
    pm = meshing.generate_polyhedra(smp.hulls[:5], smp.placements[:5], 0.008, order=1)
    grain = bulk_mod.MATERIAL.defaults()  # the default grain, for which the default CIE law is valid
    bm, cm = bulk_mod.build_breakable_model(pm, 1, grain, {**COHESIVE.defaults(), "enabled": True})
    scaled, added = with_mass_scaling(bm, float(np.quantile(bm.omega2_elements, 0.99)))
    assert scaled.omega2_elements.max() <= np.quantile(bm.omega2_elements, 0.99) * (1 + 1e-9)
    assert scaled.mass.sum() == pytest.approx(bm.mass.sum() * (1 + added), rel=1e-12)
    assert 0 < added < 0.01
    con = {**contact_mod.CONTACT.defaults(), "enabled": True}
    w2 = []
    for m in (bm, scaled):
        ct = contact_mod.build_contact(m, pm, con, {}, cm)
        w2.append(time_step.estimate(m, [cm, ct], bulk_mod.make_solver(m, 0.0, cm, ct), "assembled").omega2)
    print(f"[measured] {bm.n_cells} tets with CIEs and contact, 1 % of the elements scaled ({100 * added:.2f} % mass): "
          f"assembled omega_max^2 {w2[0]:.3e} -> {w2[1]:.3e} 1/s^2, critical step x{np.sqrt(w2[0] / w2[1]):.2f}")
    assert w2[1] < 0.85 * w2[0]
