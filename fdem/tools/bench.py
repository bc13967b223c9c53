"""`fdem bench`: throughput of the bulk explicit loop (internal force + central-difference
update) in tet-steps per second, against the same loop written the way a FEniCSx user would
(the UFL residual re-assembled by dolfinx every step, lumped mass, same mesh, same broken
space, same quadrature). Also checks that 1 and 2 threads give bitwise identical states.
"""

from __future__ import annotations

import math
import time

import numpy as np

from fdem import _kernels
from fdem.fem import dolfinx_backend
from fdem.physics import bulk as model_mod
from fdem.geometry.meshing import ParticleMesh

from fdem.physics.bulk import MATERIAL as _MATERIAL

MATERIAL = _MATERIAL.defaults()


def _box_particles(target_cells: int) -> ParticleMesh:
    n = max(2, round((target_cells / 6) ** (1 / 3)))
    mesh = dolfinx_backend.unit_box_mesh(n, side=0.1)
    n_cells = dolfinx_backend.num_cells(mesh)
    return ParticleMesh(mesh=mesh, particle_of_cell=np.zeros(n_cells, np.int32), n_particles=1, geometry_order=1)


def _timed(fn, min_time: float = 0.5, first: int = 2) -> tuple[float, int]:
    """Runs fn(k) with growing k until it takes min_time; returns (seconds per step, steps)."""
    fn(1)  # warm-up
    k = first
    while True:
        t0 = time.perf_counter()
        fn(k)
        t = time.perf_counter() - t0
        if t >= min_time or k >= 100_000:
            return t / k, k
        k = max(2 * k, int(k * min_time / max(t, 1e-6)))


def _initial_velocity(n_nodes: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.1, 0.1, size=(n_nodes, 3))


def run_bench(sizes=(10_000, 100_000), orders=(1, 2), threads=(1, 2), steps: int = 0,
              dolfinx: bool = True, log=print, cohesive: bool = True, contact: bool = True,
              cie_orders=("facet", "cell")) -> list[dict]:
    results = []
    for size in sizes:
        particles = _box_particles(size)
        for order in orders:
            model = model_mod.build_bulk_model(particles, order, MATERIAL, broken=True)
            dt = 0.5 * model.stable_time_step()
            v0 = _initial_velocity(model.layout.n_nodes)
            states = {}
            rates = {}
            for nt in threads:
                _kernels.set_num_threads(nt)
                solver = model_mod.make_solver(model, dt)
                solver.set_velocity(v0)
                solver.initialise()
                if steps:
                    t0 = time.perf_counter()
                    solver.advance(steps)
                    per_step = (time.perf_counter() - t0) / steps
                else:
                    per_step, _ = _timed(solver.advance)
                rates[nt] = model.n_cells / per_step
                # Determinism: the same 20 steps from the same state on every thread count.
                check = model_mod.make_solver(model, dt)
                check.set_velocity(v0)
                check.initialise()
                check.advance(20)
                states[nt] = np.array(check.x)
            ufl_rate = math.nan
            if dolfinx:
                loop = dolfinx_backend.UFLExplicitLoop(model.layout, model.mass, MATERIAL["law"], MATERIAL["E"],
                                                       MATERIAL["nu"], dt)
                loop.v[:] = v0.ravel()
                per_step, _ = _timed(loop.advance, min_time=0.5, first=1)
                ufl_rate = model.n_cells / per_step
            ref = states[threads[0]]
            identical = all(np.array_equal(ref, s) for s in states.values())
            for nt in threads:
                r = {"order": order, "cells": model.n_cells, "threads": nt,
                     "fdem_tet_steps_per_s": rates[nt], "dolfinx_tet_steps_per_s": ufl_rate,
                     "ratio": rates[nt] / ufl_rate if dolfinx else math.nan,
                     "speedup_vs_1_thread": rates[nt] / rates[threads[0]],
                     "bitwise_identical_threads": identical}
                results.append(r)
                if log:
                    log(f"P{order} {model.n_cells:7d} tets, {nt} thread(s): fdem {rates[nt]:.3e} tet-steps/s, "
                        f"dolfinx/UFL {ufl_rate:.3e}, ratio {r['ratio']:.1f}, "
                        f"speed-up {r['speedup_vs_1_thread']:.2f}, identical across threads: {identical}")
            if cohesive:
                for co in cie_orders:
                    results += bench_cohesive(particles, order, threads=threads, steps=steps, log=log, cie_order=co)
    if contact:
        results += bench_contact(threads=threads, steps=steps, log=log)
    _kernels.set_num_threads(max(threads))
    return results


def _smooth_velocity(X: np.ndarray, side: float = 0.1, amplitude: float = 1e-3) -> np.ndarray:
    """A smooth velocity field (the same at coincident nodes): the CIEs stay intact and elastic,
    the common state of most CIEs in a run."""
    k = 2 * math.pi / side
    return amplitude * np.stack([np.sin(k * X[:, 1]), np.sin(k * X[:, 2] + 1.0), np.sin(k * X[:, 0] + 2.0)], axis=1)


def bench_cohesive(particles: ParticleMesh, order: int, threads=(1, 2), steps: int = 0, log=print,
                   cie_order: str = "cell") -> list[dict]:
    """Cost of the cohesive interface elements on the broken box: a CIE on every interior facet
    (fdem.physics.cohesive.COHESIVE defaults, lognormal f_t). Times the explicit loop with and without the
    CIEs at the same time step; the difference is the cohesive update (kernel + gather in the
    fused sweep). Keys: fdem_cie_steps_per_s (CIE-steps per second of that difference) and
    cie_cost_per_tet_cost (time per CIE over the bulk time per tet); also checks that 1 and 2
    threads give bitwise identical states. cie_order: the CIE numbering (cohesive.numbering)."""
    from fdem.physics.cohesive import COHESIVE

    params = {**COHESIVE.defaults(), "enabled": True, "numbering": cie_order}
    bulk, coh = model_mod.build_breakable_model(particles, order, MATERIAL, params, seed=1)
    dt = 0.5 * bulk.stable_time_step(coh)
    v0 = _smooth_velocity(bulk.layout.X)

    def solver_for(with_cie: bool):
        s = model_mod.make_solver(bulk, dt, coh.copy() if with_cie else None)
        s.set_velocity(v0)
        s.initialise()
        return s

    def per_step(s):
        if steps:
            t0 = time.perf_counter()
            s.advance(steps)
            return (time.perf_counter() - t0) / steps
        return _timed(s.advance)[0]

    out, states = [], {}
    for nt in threads:
        _kernels.set_num_threads(nt)
        t_bulk = per_step(solver_for(False))
        t_full = per_step(solver_for(True))
        t_cie = max(t_full - t_bulk, 1e-12)
        check = solver_for(True)
        check.advance(20)
        states[nt] = (np.array(check.x), np.array(check.terms[0].psi))
        out.append({"case": "cohesive", "cie_order": cie_order, "order": order, "cells": bulk.n_cells, "cies": coh.n_cie, "threads": nt,
                    "fdem_cie_steps_per_s": coh.n_cie / t_cie,
                    "cie_cost_per_tet_cost": (t_cie / coh.n_cie) / (t_bulk / bulk.n_cells),
                    "fdem_tet_steps_per_s_with_cies": bulk.n_cells / t_full})
    ref = states[threads[0]]
    identical = all(np.array_equal(ref[0], s[0]) and np.array_equal(ref[1], s[1]) for s in states.values())
    for r in out:
        r["bitwise_identical_threads"] = identical
        if log:
            log(f"P{order} {r['cells']:7d} tets + {r['cies']:7d} CIEs ({cie_order} order), {r['threads']} thread(s): "
                f"{r['fdem_cie_steps_per_s']:.3e} CIE-steps/s, CIE cost / tet cost {r['cie_cost_per_tet_cost']:.2f}, "
                f"{r['fdem_tet_steps_per_s_with_cies']:.3e} tet-steps/s with CIEs, identical across threads: {identical}")
    return out


# Kuhn's split of the unit cube into 6 tets around the diagonal 0-7 (corner c = x + 2y + 4z).
KUHN_TETS = np.array([[0, 1, 3, 7], [0, 3, 2, 7], [0, 2, 6, 7], [0, 6, 4, 7], [0, 4, 5, 7], [0, 5, 1, 7]])
CUBE_CORNERS = np.array([[(c >> 0) & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)])  # corner c at (x, y, z)


def loose_cubes(n_cubes: int, side: float = 0.01, seed: int = 3):
    """n_cubes loose cubic particles (6 tets each, randomly rotated) on a lattice with gaps, as
    arrays: points, cells, particle ids, and the box that holds them (lo, hi)."""
    rng = np.random.default_rng(seed)
    nx = max(1, round((n_cubes / 2) ** (1 / 3)))
    ny = nx
    nz = int(math.ceil(n_cubes / (nx * ny)))
    pitch = 1.8 * side  # > sqrt(3) side: rotated cubes never overlap at the start
    corner = CUBE_CORNERS - 0.5
    pts, cells, part = [], [], []
    for k in range(n_cubes):
        i, j, l = k % nx, (k // nx) % ny, k // (nx * ny)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        centre = pitch * (np.array([i, j, l], dtype=float) + 0.5)
        pts.append(centre + side * corner @ R.T)
        cells.append(KUHN_TETS + 8 * k)
        part.append(np.full(6, k))
    lo = np.zeros(3)
    hi = pitch * np.array([nx, ny, nz + 2], dtype=float)
    return np.concatenate(pts), np.concatenate(cells), np.concatenate(part), lo, hi


def bench_contact(sizes=(1_000, 10_000), threads=(1, 2), steps: int = 0, log=print) -> list[dict]:
    """Contact on a box of loose cubic particles (6 P1 tets each, all of them with free faces,
    E = 10 MPa so that they move) settling under gravity from random velocities (0.5 m/s)
    between a floor and four walls (rigid platens, mu = 0.577 between particles, 0.1 on the
    platens). ``sizes`` are numbers of candidate tets (participating contact elements). Times the
    explicit loop with and without contact from the same state (after 150 warm-up steps, in
    which the particles come into contact; then ``steps`` timed steps, 0 = 200, the same for
    every size and thread count) and reads the driver's own timers. Keys:
    fdem_contact_pair_steps_per_s (candidate pairs, tet-tet and tet-platen, times steps, per
    second of contact time), broad_phase_share (search time / step time), contact_share,
    time_per_step_per_candidate_tet_ns, time_per_candidate_pair_step_ns and their ratios to the
    smallest size (cost_per_candidate_{tet,pair}_vs_smallest; 1 = linear growth),
    bitwise_identical_threads (the same steps on every thread count)."""
    from fdem.physics import contact as contact_mod
    from fdem.physics.contact import CONTACT
    from fdem.physics.platens import PLATEN
    from fdem.geometry import meshing

    material = {"law": "neo-hookean", "E": 1e7, "nu": 0.25, "rho": 2700.0}
    out = []
    per_tet = {}
    for size in sizes:
        n_cubes = max(2, int(round(size / 6)))
        pts, cells, part, lo, hi = loose_cubes(n_cubes)
        particles = meshing.from_arrays(pts, cells, part)
        bulk = model_mod.build_bulk_model(particles, 1, material, broken=False)
        faces = ("x_min", "x_max", "y_min", "y_max", "z_min")
        platens = {f: {**PLATEN.defaults(), "at": "point", "point": list(lo if f.endswith("min") else hi),
                       "normal": [(1.0 if f.endswith("min") else -1.0) * (a == f[0]) for a in "xyz"]} for f in faces}
        cm = contact_mod.build_contact(bulk, particles, {**CONTACT.defaults(), "enabled": True}, platens)
        dt = 0.8 * bulk.stable_time_step(contact=cm)
        rng = np.random.default_rng(1)
        v_particle = rng.uniform(-0.5, 0.5, size=(n_cubes, 3))
        node_particle = np.zeros(bulk.layout.n_nodes, dtype=np.int64)
        node_particle[bulk.layout.cell_nodes.ravel()] = np.repeat(particles.particle_of_cell, 4)
        v0 = v_particle[node_particle]
        g = bulk.mass[:, None] * np.array([0.0, 0.0, -9.81])
        warm = 150
        n_steps = steps or 200  # the same on every size and thread count
        states = {}
        for nt in threads:
            _kernels.set_num_threads(nt)

            def fresh(with_contact):
                c = cm.copy() if with_contact else None
                s = model_mod.make_solver(bulk, dt, contact=c)
                s.set_loads(g)
                s.set_velocity(v0)
                s.initialise()
                s.advance(warm)
                return s, (c.driver if c is not None else None)

            s, drv = fresh(True)
            st0 = drv.stats()
            pairs, touching = [], []
            done = 0
            t0 = time.perf_counter()
            while done < n_steps:
                k = min(10, n_steps - done)
                s.advance(k)  # in chunks, to average the candidate count
                done += k
                st = drv.stats()
                pairs.append(st["pairs"] + st["platen_pairs"])
                touching.append(st["touching"] + st["touching_platen"])
            t_step = (time.perf_counter() - t0) / n_steps
            st1 = drv.stats()
            states[nt] = np.array(s.x)
            b, _ = fresh(False)
            t0 = time.perf_counter()
            b.advance(n_steps)
            t_bulk = (time.perf_counter() - t0) / n_steps
            t_contact = (st1["t_update"] - st0["t_update"]) / n_steps
            t_search = (st1["t_search"] - st0["t_search"]) / n_steps
            t_narrow = (st1["t_narrow"] - st0["t_narrow"]) / n_steps
            n_active = drv.n_active
            r = {"case": "contact", "order": 1, "cells": bulk.n_cells, "particles": n_cubes, "candidate_tets": int(n_active),
                 "threads": nt, "steps": n_steps, "candidate_pairs_mean": float(np.mean(pairs)),
                 "touching_mean": float(np.mean(touching)),
                 "searches": int(st1["searches"] - st0["searches"]),
                 "fdem_contact_pair_steps_per_s": float(np.mean(pairs)) / t_contact,
                 "broad_phase_share": t_search / t_step, "narrow_phase_share": t_narrow / t_step,
                 "contact_share": t_contact / t_step,
                 "time_per_step_s": t_step, "bulk_time_per_step_s": t_bulk,
                 "time_per_step_per_candidate_tet_ns": 1e9 * t_contact / n_active,
                 "time_per_candidate_pair_step_ns": 1e9 * t_contact / float(np.mean(pairs))}
            per_tet.setdefault(nt, []).append((r["time_per_step_per_candidate_tet_ns"], r["time_per_candidate_pair_step_ns"]))
            out.append(r)
        ref = states[threads[0]]
        identical = all(np.array_equal(ref, x) for x in states.values())
        for r in out:
            if r["cells"] == bulk.n_cells:
                r["bitwise_identical_threads"] = identical
    for r in out:
        r["cost_per_candidate_tet_vs_smallest"] = r["time_per_step_per_candidate_tet_ns"] / per_tet[r["threads"]][0][0]
        r["cost_per_candidate_pair_vs_smallest"] = r["time_per_candidate_pair_step_ns"] / per_tet[r["threads"]][0][1]
        if log:
            log(f"contact: {r['candidate_tets']:6d} candidate tets ({r['particles']} cubes), {r['threads']} thread(s): "
                f"{r['fdem_contact_pair_steps_per_s']:.3e} pair-steps/s, {r['candidate_pairs_mean']:.0f} candidate pairs, "
                f"{r['touching_mean']:.0f} touching, {r['searches']} searches in {r['steps']} steps, broad phase "
                f"{100 * r['broad_phase_share']:.1f} % / contact {100 * r['contact_share']:.1f} % of the step, "
                f"{r['time_per_step_per_candidate_tet_ns']:.0f} ns per candidate tet-step "
                f"(x{r['cost_per_candidate_tet_vs_smallest']:.2f} vs the smallest; per candidate pair "
                f"{r['time_per_candidate_pair_step_ns']:.0f} ns, x{r['cost_per_candidate_pair_vs_smallest']:.2f}), identical across threads: "
                f"{r['bitwise_identical_threads']}")
    return out


def _step_split(run, drv, st0: dict, ts0: dict, t_step: float, n_steps: int) -> tuple[dict, dict]:
    """The per-step wall time of each term over the last n_steps (from the solver's term timers
    and the contact driver's stats at the start, st0 and ts0), and the common split keys: bulk
    with the node update (the rest of the step), contact with its broad and narrow phase."""
    st1, ts1 = drv.stats(), dict(run.solver.term_seconds)
    per = {k: (ts1[k] - ts0.get(k, 0.0)) / n_steps for k in ts1}
    return per, {"time_per_step_s": t_step, "steps_per_s": 1.0 / t_step, "bulk_and_update_s": t_step - sum(per.values()),
                 "contact_s": per.get("contact", 0.0), "broad_phase_s": (st1["t_search"] - st0["t_search"]) / n_steps,
                 "narrow_phase_s": (st1["t_narrow"] - st0["t_narrow"]) / n_steps}


def _split_text(r: dict, middle: str = "") -> str:
    """The per-step split of a _step_split row as one log phrase (us per step)."""
    return (f"{r['steps_per_s']:.0f} steps/s; per step {1e6 * r['time_per_step_s']:.0f} us = bulk+update "
            f"{1e6 * r['bulk_and_update_s']:.0f}, {middle}contact {1e6 * r['contact_s']:.0f} (broad "
            f"{1e6 * r['broad_phase_s']:.0f}, narrow {1e6 * r['narrow_phase_s']:.0f})")


def _mark_thread_identity(out: list[dict], states: dict) -> bool:
    """Sets bitwise_identical_threads on every row: the final positions of all thread counts equal."""
    first = next(iter(states.values()))
    identical = all(np.array_equal(first, x) for x in states.values())
    for r in out:
        r["bitwise_identical_threads"] = identical
    return identical


def bench_packed_sample(sample_dir=None, threads=(1, 2), steps: int = 0, log=print) -> list[dict]:
    """The packing model (fdem.experiments.sample.Packer: coarse unbreakable P1 hull meshes,
    frictionless contact, bottom and top platens, the cylinder wall, gravity) on a packed sample
    (default: the committed tests/data/tiny_sample): a dense packing at rest, so that the
    contact set is the one a packing run ends with. After 200 warm-up steps, ``steps`` timed
    steps (0 = 2000) on every thread count; the same steps without any contact term give the
    bulk cost. Keys: steps_per_s, the per-step split (bulk_and_update, contact with its
    broad_phase and narrow_phase parts, wall), fdem_contact_pair_steps_per_s,
    contact_vs_bulk (contact time / bulk time per step: the issue's target is at most 1),
    bitwise_identical_threads."""
    from pathlib import Path
    from types import SimpleNamespace

    from fdem import config
    from fdem.experiments import sample as sample_exp
    from fdem.samples import sample as sample_mod

    folder = Path(sample_dir) if sample_dir else Path(__file__).resolve().parents[2] / "tests" / "data" / "tiny_sample"
    smp = sample_mod.load(folder)
    cfg = config.load(sample_exp.SCHEMA, None, [f"sample.diameter={2 * smp.radius!r}"], 0)
    n_steps = steps or 2000
    warm = 200
    out, states = [], {}
    for nt in threads:
        cfg["run"]["threads"] = nt
        packer = sample_exp.Packer(cfg, smp.hulls, SimpleNamespace(placements=smp.placements), log=None)
        run = packer.run
        run.solver.advance(warm)
        drv = packer.contact.driver
        st0, ts0 = drv.stats(), dict(run.solver.term_seconds)
        pairs, touching = [], []
        t0 = time.perf_counter()
        done = 0
        while done < n_steps:
            k = min(100, n_steps - done)
            run.solver.advance(k)
            done += k
            st = drv.stats()
            pairs.append(st["pairs"] + st["platen_pairs"])
            touching.append(st["touching"] + st["touching_platen"])
        t_step = (time.perf_counter() - t0) / n_steps
        st1 = drv.stats()
        per, split = _step_split(run, drv, st0, ts0, t_step, n_steps)
        states[nt] = np.array(run.solver.x)
        bulk_only = model_mod.make_solver(packer.model, run.dt)
        bulk_only.set_velocity(np.asarray(run.solver.v))
        bulk_only.initialise()
        t0 = time.perf_counter()
        bulk_only.advance(n_steps)
        t_bulk = (time.perf_counter() - t0) / n_steps
        t_contact = split["contact_s"]
        r = {"case": "packed_sample", "order": 1, "cells": packer.model.n_cells, "particles": len(smp), "threads": nt,
             "steps": n_steps, "dt_s": run.dt, "added_mass_fraction": packer.added_mass, **split,
             "bulk_time_per_step_s": t_bulk, "wall_s": per.get("wall", 0.0),
             "candidate_pairs_mean": float(np.mean(pairs)), "touching_mean": float(np.mean(touching)),
             "exact_tests_mean": (st1["exact_tests"] - st0["exact_tests"]) / n_steps,
             "searches": int(st1["searches"] - st0["searches"]),
             "fdem_contact_pair_steps_per_s": float(np.mean(pairs)) / t_contact if t_contact > 0 else math.nan,
             "contact_vs_bulk": t_contact / t_bulk}
        out.append(r)
    identical = _mark_thread_identity(out, states)
    for r in out:
        if log:
            log(f"packed sample: {r['particles']} particles, {r['cells']} P1 tets, {r['threads']} thread(s), dt "
                f"{r['dt_s']:.2e} s, added mass {100 * r['added_mass_fraction']:.2f} %: {_split_text(r)}, "
                f"wall {1e6 * r['wall_s']:.0f}; {r['candidate_pairs_mean']:.0f} candidate pairs, {r['exact_tests_mean']:.0f} "
                f"past the box and plane tests, {r['touching_mean']:.0f} touching, {r['fdem_contact_pair_steps_per_s']:.3e} pair-steps/s; contact / bulk {r['contact_vs_bulk']:.2f}; "
                f"identical across threads: {identical}")
    return out


def bench_crushing(threads=(1, 2), steps: int = 0, log=print) -> list[dict]:
    """The default crushing run's model (`fdem crush`: 673 P2 tets with CIEs, contact, platens)
    from its start, ``steps`` steps (0 = 3000) on every thread count: steps per second and the
    per-step split (bulk forces with the node update, the CIEs, contact with its broad and
    narrow phase, platens), and whether the threads give the same doubles."""
    from fdem import config
    from fdem.experiments import crushing

    n_steps = steps or 3000
    out, states = [], {}
    for nt in threads:
        cfg = config.load(crushing.CRUSH, None, [f"run.threads={nt}"], None)
        run = crushing.CrushRun(cfg).engine
        drv = run.contact.driver
        st0, ts0 = drv.stats(), dict(run.solver.term_seconds)
        t0 = time.perf_counter()
        run.solver.advance(n_steps)
        t_step = (time.perf_counter() - t0) / n_steps
        per, split = _step_split(run, drv, st0, ts0, t_step, n_steps)
        states[nt] = np.array(run.solver.x)
        out.append({"case": "crushing", "order": 2, "cells": run.model.n_cells, "cies": run.cohesive.n_cie, "threads": nt,
                    "steps": n_steps, "dt_s": run.dt, **split, "cohesive_s": per.get("cohesive", 0.0),
                    "other_terms_s": sum(v for k, v in per.items() if k not in ("cohesive", "contact"))})
    identical = _mark_thread_identity(out, states)
    for r in out:
        if log:
            cies = f"CIEs {1e6 * r['cohesive_s']:.0f}, "
            log(f"crushing (default run, first {r['steps']} steps): {r['cells']} P2 tets + {r['cies']} CIEs, {r['threads']} thread(s): "
                f"{_split_text(r, cies)}, other terms {1e6 * r['other_terms_s']:.0f}; identical across threads: {identical}")
    return out


def bench_time_step(sample_dir=None, log=print) -> list[dict]:
    """The stable step of the default crushing run (`fdem crush`) and of the packing model on a
    packed sample, from the sum of bounds and from the assembled estimate (fdem.run.time_step):
    omega_max^2 of each, the gain in dt (= the factor fewer steps), Lanczos steps and the wall
    time of the estimate."""
    from pathlib import Path
    from types import SimpleNamespace

    from fdem import config
    from fdem.experiments import crushing
    from fdem.experiments import sample as sample_exp
    from fdem.run import time_step
    from fdem.samples import sample as sample_mod

    engines = [("crushing", crushing.CrushRun(config.load(crushing.CRUSH, None, [], None)).engine)]
    folder = Path(sample_dir) if sample_dir else Path(__file__).resolve().parents[2] / "tests" / "data" / "tiny_sample"
    smp = sample_mod.load(folder)
    cfg = config.load(sample_exp.SCHEMA, None, [f"sample.diameter={2 * smp.radius!r}"], 0)
    engines.append(("packed_sample", sample_exp.Packer(cfg, smp.hulls, SimpleNamespace(placements=smp.placements), log=None).run))
    out = []
    for case, run in engines:
        t0 = time.perf_counter()
        est = time_step.estimate(run.model, run.terms[1:], run.solver, "assembled")
        wall = time.perf_counter() - t0
        r = {"case": f"time_step_{case}", "cells": run.model.n_cells, "omega2_bounds": est.omega2_bounds,
             "omega2_assembled": est.omega2, "dt_gain": math.sqrt(est.omega2_bounds / est.omega2),
             "lanczos_iterations": est.iterations, "estimate_wall_s": wall}
        out.append(r)
        if log:
            log(f"stable step, {case} ({r['cells']} tets): omega^2 bounds {r['omega2_bounds']:.3e}, assembled "
                f"{r['omega2_assembled']:.3e} 1/s^2: dt x {r['dt_gain']:.3f} ({r['lanczos_iterations']} Lanczos steps, {r['estimate_wall_s']:.2f} s)")
    return out


def add_parser(sub, common=None) -> None:
    p = sub.add_parser("bench", help="benchmark of the kernels against a dolfinx/UFL loop")
    p.add_argument("--json", action="store_true", help="one JSON object per case on stdout")
    p.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000], help="approximate tet counts")
    p.add_argument("--orders", type=int, nargs="+", default=[1, 2])
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--steps", type=int, default=0, help="steps per case (0 = automatic)")
    p.add_argument("--no-dolfinx", action="store_true", help="skip the dolfinx reference loop")
    p.add_argument("--no-cohesive", action="store_true", help="skip the cohesive-element benchmark")
    p.add_argument("--no-contact", action="store_true", help="skip the contact benchmark")
    p.add_argument("--cie-orders", nargs="+", default=["facet", "cell"], choices=["facet", "cell"],
                   help="CIE numberings of the cohesive benchmark (build_breakable_model's cie_order)")
    p.add_argument("--no-packed-sample", action="store_true", help="skip the packed-sample benchmark")
    p.add_argument("--no-time-step", action="store_true", help="skip the stable-step comparison (bounds against assembled)")
    p.add_argument("--no-crushing", action="store_true", help="skip the crushing-run case (cost split of `fdem crush`'s model)")
    p.add_argument("--sample", default=None, help="sample folder of the packed-sample case (default: tests/data/tiny_sample)")
    p.set_defaults(func=_command)


def _command(args) -> int:
    import json

    results = run_bench(sizes=args.sizes, orders=args.orders, threads=args.threads, steps=args.steps,
                        dolfinx=not args.no_dolfinx, log=None if args.json else print,
                        cohesive=not args.no_cohesive, contact=not args.no_contact, cie_orders=args.cie_orders)
    if not args.no_packed_sample:
        results += bench_packed_sample(args.sample, threads=args.threads, steps=args.steps, log=None if args.json else print)
    if not args.no_crushing:
        results += bench_crushing(threads=args.threads, steps=args.steps, log=None if args.json else print)
    if not args.no_time_step:
        results += bench_time_step(args.sample, log=None if args.json else print)
    if args.json:
        for r in results:
            print(json.dumps(r))
    return 0
