"""Counts, memory and the projected cost of a triaxial test on a sample, before making it
(`fdem sample --dry-run`; docs/sample.md, docs/performance.md).

Counts: the expected number of particles (size distribution, void ratio, container); tets and
interior facets (CIEs) per particle from meshing a few drawn hulls at the run's h and order,
scaled by volume; the paper's way of counting CIEs (linear sub-triangles: 4 per 6-node facet).
Cost: steps = (consolidation + shearing) / dt; the shearing's duration with the slow start and
the rate of the inertial number I = eps_dot d50 sqrt(rho/p) (docs/triaxial.md), the
consolidation's as measured on the demo sample; dt and the cost per tet-step as measured on the
breakable demo triaxial (P1; contact and membrane contact are most of a step there), scaled with
h; for P2 (no triaxial measured) dt from the crushing sphere and the cost its bulk and CIEs plus
the P1 run's contact per tet. Memory per tet as measured on the breakable demo triaxial.
"""

from __future__ import annotations

import math

import numpy as np

from fdem.geometry import polyhedra

# The breakable demo triaxial (demo sample, P1, h = 8 mm, 22,213 tets, 35,529 CIEs; docs/triaxial.md):
# dt = 2.725e-8 s (the assembled estimate at safety 0.8; slivers of the hull meshes set it),
# ~17 steps/s on one core while shearing (the other core busy), 920 MB resident of which 157 MB
# are the interpreter and libraries, consolidation 2.85 ms of simulated time.
DT_REFERENCE = {1: (2.725e-8, 0.008), 2: (2.94e-8, 0.010)}  # (dt [s], at h [m]); P2: the crushing sphere
P1_COST = 1.0 / (17.0 * 22213)           # s per tet-step, all terms
P1_BULK_AND_CIES = 0.156 * P1_COST       # their share in a perf profile of that run (docs/performance.md)
COST_PER_TET_STEP = {1: P1_COST, 2: 1.0 / 8.5e5 + (P1_COST - P1_BULK_AND_CIES)}  # P2: bulk + CIEs from fdem bench
BYTES_PER_TET = {1: (920e6 - 157e6) / 22213, 2: (920e6 - 157e6) / 22213 * 10 / 4}  # P2: by the nodes per tet
BASE_BYTES = 157e6
CONSOLIDATION_TIME = 2.85e-3  # [s]


def mesh_counts(cfg: dict, n_probe: int = 12, seed: int = 1) -> dict:
    """Tets and interior facets per m^3 of particle, from meshing n_probe drawn hulls."""
    from fdem.experiments.sample import size_distribution
    from fdem.geometry.meshing import generate_polyhedra

    s = cfg["sample"]
    rng = np.random.default_rng(seed)
    d = size_distribution(s).sample_number(n_probe, rng)
    hulls = polyhedra.random_hulls(d, rng, n_vertices=s["n_vertices"], axis_ratios=(s["axis_ratio_min"], 1.0))
    placements = [(np.eye(3), np.array([0.1 * i, 0.0, 0.0])) for i in range(n_probe)]
    pm = generate_polyhedra(hulls, placements, s["mesh_h"], order=s["mesh_order"], h_relative=s["h_relative"])
    from fdem.fem import dolfinx_backend

    v = dolfinx_backend.cell_vertices(pm.mesh)
    faces = np.sort(np.concatenate([v[:, [1, 2, 3]], v[:, [0, 2, 3]], v[:, [0, 1, 3]], v[:, [0, 1, 2]]]), axis=1)
    _, count = np.unique(faces, axis=0, return_counts=True)
    interior = int(np.sum(count == 2))
    volume = sum(h.volume for h in hulls)
    return {"tets_per_m3": pm.n_cells / volume, "cies_per_m3": interior / volume,
            "tets_per_particle_probe": pm.n_cells / n_probe}


def project(cfg: dict, pressure: float = 0.8e6, inertial_number: float = 1e-2, eps_max: float = 0.16) -> dict:
    from fdem.experiments.sample import container_diameter, size_distribution, target_solid_volume, target_void_ratio

    s = cfg["sample"]
    V_s = target_solid_volume(s)
    dist = size_distribution(s)
    n = dist.expected_count(V_s)
    mc = mesh_counts(cfg)
    tets = mc["tets_per_m3"] * V_s
    cies = mc["cies_per_m3"] * V_s
    from fdem.experiments.triaxial import SHEAR, shear_duration

    order = s["mesh_order"]
    h = s["mesh_h"] * (s["d50"] if s["h_relative"] else 1.0)
    dt_ref, h_ref = DT_REFERENCE[order]
    dt = dt_ref * h / h_ref
    rho = cfg["material"]["rho"]
    eps_dot = inertial_number / (s["d50"] * math.sqrt(rho / pressure))
    steps = (CONSOLIDATION_TIME + shear_duration({**SHEAR.defaults(), "max_strain": eps_max}, eps_dot)) / dt
    seconds_per_core = steps * tets * COST_PER_TET_STEP[order]
    return {"particles": n, "diameter_m": container_diameter(s), "height_m": s["height_ratio"] * container_diameter(s),
            "tets": tets, "cies": cies, "cie_subtriangles": cies * (4 if order == 2 else 1), "tets_per_particle": tets / n,
            "memory_GB": (BASE_BYTES + tets * BYTES_PER_TET[order]) / 1e9, "dt_s": dt, "strain_rate_per_s": eps_dot, "steps": steps,
            "core_hours": seconds_per_core / 3600, "pressure_Pa": pressure, "inertial_number": inertial_number,
            "void_ratio": target_void_ratio(s)}


def report(cfg: dict) -> str:
    p = project(cfg)
    s = cfg["sample"]
    return (f"sample preset {s['preset']!r}: D = {1e3 * p['diameter_m']:.0f} mm, H = {1e3 * p['height_m']:.0f} mm, "
            f"~{p['particles']:.0f} particles (e = {p['void_ratio']})\n"
            f"mesh h = {s['mesh_h']:g}{' x d_eq' if s['h_relative'] else ' m'}, P{s['mesh_order']}: ~{p['tets']:.3g} tets "
            f"({p['tets_per_particle']:.0f} per particle), ~{p['cies']:.3g} CIEs = {p['cie_subtriangles']:.3g} linear "
            f"sub-triangles (the paper's count), memory ~{p['memory_GB']:.2f} GB in one process\n"
            f"triaxial at {p['pressure_Pa'] / 1e6:g} MPa to 16 % axial strain at inertial number {p['inertial_number']:g}: "
            f"strain rate {p['strain_rate_per_s']:.3g} 1/s, dt ~{p['dt_s']:.2e} s, ~{p['steps']:.3g} steps, "
            f"~{p['core_hours']:.3g} core-hours (~{p['core_hours'] / 2:.3g} h on 2 cores at ideal scaling; "
            f"~{p['core_hours'] / 24:.3g} h on 24 cores); the paper: 37 h on 24 cores")
