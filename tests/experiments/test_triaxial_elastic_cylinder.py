"""The triaxial test's measurement chain on a solid whose answer is known: one elastic
(neo-Hookean, small strain) 12-sided prism in place of the grains, inside the membrane whose 12
columns lie on its edges, frictionless platens and membrane. Consolidation must give the bulk
response and shearing at constant sigma_3 the uniaxial one, dq/deps_a = E, each within 2 %; the
lateral stress the membrane passes on must be the cell pressure (1 %).

The volume is the one the membrane and the platens enclose, as a cell-volume measurement in the
laboratory: the membrane's end rings stay clamped at the platens' radius, like end caps, so the
first and last of its rows (membrane.end_row_height = h_e high) bridge from the ring to the
sample and take half the radial motion only: the radial part of eps_v is measured (1 - h_e/H)
times (docs/triaxial.md, "Membrane ends"). The expected values below include that factor; the
clamps also take the pressure of half these rows, h_e/H = 0.6 % of the load. The membrane, wrinkled where it
is compressed, carries nothing here: its ring forces stay small. Errors the test would catch: a
volume off the solid (skin, clearance), platen or membrane penetration, a servo or area error, a
pressure lost to the clamps or amplified by the membrane's thickness, a sign."""
import math

import numpy as np
import pytest

from fdem import config
from fdem.experiments import triaxial
from fdem.geometry import polyhedra
from fdem.samples.sample import Sample

N, R, H = 12, 0.02, 0.08          # prism: sides, vertex radius, height [m]
E, NU, P = 2e7, 0.2, 5e4          # solid's Young's modulus, Poisson's ratio; confining pressure [Pa]
K = E / (3 * (1 - 2 * NU))
N_Z = 16                          # membrane rows (edge_length 5 mm on H)
H_E = 5e-4                        # height of its end rows (membrane.end_row_height; default 1 mm)
BRIDGE = 1 - H_E / H              # the share of the radial motion the membrane-enclosed volume sees


@pytest.fixture(scope="module")
def cylinder(tmp_path_factory):
    base = tmp_path_factory.mktemp("cylinder")
    a = 2 * math.pi * np.arange(N) / N
    ring = np.column_stack([R * np.cos(a), R * np.sin(a)])
    pts = np.vstack([np.column_stack([ring, np.full(N, -H / 2)]), np.column_stack([ring, np.full(N, H / 2)])])
    hull = polyhedra.hull_from_points(pts)
    folder = base / "sample"
    folder.mkdir()
    Sample([hull], np.eye(3)[None], np.array([[0.0, 0.0, H / 2]]), R, H).save(folder)
    (folder / "summary.json").write_text("{}")
    skin = 1e-3
    sets = [f'triaxial.sample="{folder}"', "specimen.h=0.01", f"material.E={E}", f"material.nu={NU}",
            'cohesive.breakable="none"', f"contact.eps_p={20 * E}", "contact.friction.particle_platen=0.0",
            f"membrane.n_theta={N}", f"membrane.n_z={N_Z}", f"membrane.end_row_height={H_E}", f"membrane.contact.skin={skin}", "membrane.contact.friction=0.0",
            "membrane.contact.penalty=300.0",
            # the membrane's inner face on the prism's faces: mid-surface apothem - skin = the prism's apothem
            f"triaxial.membrane_gap={skin * (1 / math.cos(math.pi / N) - 1)!r}",
            f"triaxial.pressure={P}", "triaxial.pressure_ramp=2e-3", "triaxial.consolidation_max_time=0.05",
            # the servo slower than the prism's axial wave transit (H / c = 0.9 ms)
            f"triaxial.servo_modulus={E}", "triaxial.servo_time=3e-3", "triaxial.checkpoint_minutes=1e6",
            "shear.strain_rate=0.25", "shear.max_strain=0.004", "shear.ramp_strain=5e-4", "shear.start_strain=0", "shear.history_strain=1e-4",
            "shear.damping=200.0", "shear.field_strain=0.0", "shear.snapshot_strains=[0.0]"]
    cfg = config.load(triaxial.SCHEMA, None, sets, 0)
    out = base / "run"
    summary = triaxial.TriaxialTest(cfg, log=lambda *a: None).run(out, progress=False)
    lines = (out / "history.csv").read_text().splitlines()
    head = lines[0].split(",")
    rows = [dict(zip(head, map(float, ln.split(",")))) for ln in lines[1:]]
    return summary, rows


def test_consolidation_gives_the_bulk_modulus(cylinder):
    summary, rows = cylinder
    end = [r for r in rows if r["stage"] == 0][-1]
    assert summary["consolidation_outcome"] == "consolidated"
    s1, s3 = end["sigma_1_Pa"], end["sigma_3_Pa"]
    assert s1 == pytest.approx(P, rel=0.011) and s3 == pytest.approx(P, rel=1e-12)
    assert end["sigma_r_membrane_Pa"] == pytest.approx(P, rel=0.01)
    ea, er = (s1 - 2 * NU * s3) / E, (s3 - NU * (s1 + s3)) / E
    ev = ea + 2 * er * BRIDGE  # p_mean / K with the end rows' half radial motion
    print(f"[measured] consolidation: sigma_r {end['sigma_r_membrane_Pa']:.1f} Pa (p {P}), eps_v "
          f"{end['eps_v_consolidation']:.5e} (expected {ev:.5e}; p/K {(s1 + 2 * s3) / (3 * K):.5e}), eps_a "
          f"{end['eps_a_consolidation']:.5e} ({ea:.5e})")
    assert end["eps_v_consolidation"] == pytest.approx(ev, rel=0.02)
    assert end["eps_a_consolidation"] == pytest.approx(ea, rel=0.02)


def test_shearing_gives_young_modulus_and_poisson_dilatancy(cylinder):
    summary, rows = cylinder
    sh = [r for r in rows if r["stage"] == 1 and r["eps_a"] > 0.001]
    ea = np.array([r["eps_a"] for r in sh])
    q = np.array([r["q_Pa"] for r in sh])
    ev = np.array([r["eps_v"] for r in sh])
    dq = np.polyfit(ea, q, 1)[0]
    dv = np.polyfit(ea, ev, 1)[0]
    print(f"[measured] shearing: dq/deps_a {dq:.4e} Pa (E {E:.4e}), deps_v/deps_a {dv:.4f} (1 - 2 nu (1 - h_e/H) {1 - 2 * NU * BRIDGE:.4f}), "
          f"{len(sh)} rows to eps_a {ea.max():.4f}")
    assert dq == pytest.approx(E, rel=0.02)
    assert dv == pytest.approx(1 - 2 * NU * BRIDGE, rel=0.02)
    assert all(r["sigma_r_membrane_Pa"] == pytest.approx(P, rel=0.01) for r in sh)
    # the membrane carries (almost) nothing axially: its ring force against the platen force
    ring = max(abs(r["membrane_axial_force_top_N"]) for r in sh)
    assert ring < 0.01 * max(abs(r["top_force_N"]) for r in sh)
