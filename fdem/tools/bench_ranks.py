"""`fdem bench-ranks`: the cost of one step of a triaxial test on however many MPI ranks the
command is started with (mpirun -n N fdem bench-ranks --sample DIR), for the strong scaling of
docs/parallel.md. A benchmark, not a test: it measures, it asserts nothing.

The test is set up as `fdem triaxial` sets it up (its config, --set items), then advanced
--steps steps from the installation (the pressure ramping up on the membrane, the contacts of the
packing all present), or with --checkpoint from the state of a run's checkpoint (written by that
many ranks: a consolidated or sheared sample, where the membrane presses and fracture faces
touch; the stage's controls are not run, the step's cost is the same). Each rank reports its
wall time in the advance, the split of it (bulk and node update, each term), its cells, CIEs,
contact couples and ghost nodes, what its model holds and its peak resident memory after the
set-up and at the end (maxrss_setup_MB, maxrss_MB), then the time of a migration of every
particle to the next rank (docs/parallel.md, "Migration") and of the step after it (not on ranks
that each hold their own particles, run.rank_model = "own": they do not migrate). Rank 0 prints one JSON
object.
"""

from __future__ import annotations

import json
import resource
import time as wallclock

import numpy as np


def measure(cfg: dict, steps: int, comm, checkpoint=None, warmup: int = 10, search: bool = False,
            rebalance: bool = False) -> dict | None:
    """The per-rank costs of `steps` steps of the triaxial test of cfg on the ranks of comm,
    from the installation or from the state in `checkpoint` (a path); rebalance: the particles
    split anew by their work after the warm-up (Run.rebalance), then `warmup` steps more. The
    summary on rank 0, None on the others."""
    from fdem.experiments.triaxial import TriaxialTest
    from fdem.run import checkpoint as ckpt

    t0 = wallclock.perf_counter()
    test = TriaxialTest(cfg, log=lambda *a: None, comm=comm)
    setup = wallclock.perf_counter() - t0
    rss_setup = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    run = test.engine
    solver = run.solver
    if checkpoint is not None:
        ckpt.read(checkpoint, rank=comm.Get_rank()).restore(run)
        if search:  # fresh lists (searched at the first step), for comparison, or for a --set of a search buffer
            run.contact.driver.request_search()
            test.mcontact.kernel.request_search()
    solver.advance(warmup)  # the first search and the caches
    moved = None
    if rebalance:
        moved = run.rebalance()  # by the work of the warm-up's last step (migration.work_weights)
        solver.advance(warmup)
    before = dict(solver.term_seconds)
    st0 = run.contact.driver.stats()
    ms0 = test.mcontact.kernel.stats()["searches"]
    comm.Barrier()
    t1 = wallclock.perf_counter()
    solver.advance(steps)
    wall = wallclock.perf_counter() - t1
    terms = {k: float(v - before.get(k, 0.0)) for k, v in solver.term_seconds.items()}
    st = run.contact.driver.stats()
    part = run.partition
    cells = int(np.count_nonzero(part.cell_owner == part.rank)) if part is not None else run.model.n_cells
    ms = test.mcontact.kernel.stats()
    mine = {"rank": comm.Get_rank(), "maxrss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,  # kB on Linux
            "maxrss_setup_MB": rss_setup, "held_particles": int(run.particles.n_particles), "held_cells": int(run.model.n_cells),
            "wall_s": wall, "per_step_s": wall / steps, "terms_s": terms,
            "bulk_and_update_s": wall - sum(terms.values()), "cells": cells,
            "cies": int(run.cohesive.n_cie) if run.cohesive is not None else 0,
            "contact_pairs": int(st["pairs"] + st["platen_pairs"]), "contact_touching": int(st["touching"]),
            "exact_tests_per_step": (st["exact_tests"] - st0["exact_tests"]) / steps,
            "contact_search_s": st["t_search"] - st0["t_search"], "contact_narrow_s": st["t_narrow"] - st0["t_narrow"],
            "contact_searches": st["searches"] - st0["searches"], "membrane_contact_searches": ms["searches"] - ms0,
            "membrane_contact": {k: v for k, v in ms.items() if k.startswith(("couples", "touching"))},
            "ghost_nodes": int(run.contact.driver.n_ghost_nodes), "ghost_elements": int(run.contact.driver.n_ghost_elements),
            "particles": int(np.count_nonzero(part.owner == part.rank)) if part is not None else int(run.particles.n_particles),
            "rebalanced_particles": moved, "couples_by_kind": couples_by_kind(run)}
    # a migration of every particle to the next rank (the worst case; one process: the searches
    # it makes) and the step after it, which searches
    comm.Barrier()
    t2 = wallclock.perf_counter()
    some = part is not None and part.numbering is not None  # ranks holding their own particles: no migration
    if part is None:
        run.rebalance()
    elif not some:
        run.migrate(((part.owner + 1) % part.size).astype(np.int32))
    mine["migration_s"] = None if some else wallclock.perf_counter() - t2
    t3 = wallclock.perf_counter()
    solver.advance(1)
    mine["step_after_migration_s"] = None if some else wallclock.perf_counter() - t3
    ranks = comm.gather(mine, root=0)
    if comm.Get_rank() != 0:
        return None
    slowest = max(r["wall_s"] for r in ranks)
    return {"ranks": comm.Get_size(), "checkpoint": None if checkpoint is None else str(checkpoint), "time_s": solver.time,
            "steps_done": solver.steps_done, "threads": run.threads, "steps": steps, "setup_s": setup, "dt_s": run.dt,
            "n_cells": sum(r["cells"] for r in ranks), "n_particles": len(test.sample), "rank_model": test.cfg["run"]["rank_model"] if test.share is not None else "whole",
            "steps_per_s": steps / slowest, "per_rank": ranks}


def couples_by_kind(run) -> dict:
    """This rank's tet-tet couples at the last update, by what they ran (listed, exact test,
    touching) and by kind: two cells of one particle (fracture faces) or of two particles."""
    from fdem.physics.contact import couple_particles

    d = run.contact.driver
    flags = np.asarray(d.pair_work_flags())
    p = couple_particles(d, run.particles.particle_of_cell, run.model.n_cells)
    inside = (p[:, 0] == p[:, 1]) & (p[:, 0] >= 0)  # a ghost element (-1): another rank's particle
    out = {}
    for kind, sel in (("one_particle", inside), ("two_particles", ~inside)):
        out[kind] = {"listed": int(sel.sum()), "exact": int(np.sum(sel & (flags & 1 > 0))), "touching": int(np.sum(sel & (flags & 2 > 0)))}
    return out


def add_parser(sub, common=None) -> None:
    p = sub.add_parser("bench-ranks", help="cost per step of a triaxial test on the MPI ranks it runs on (docs/parallel.md)")
    p.add_argument("config", nargs="?", default=None, help="TOML configuration of the triaxial test")
    p.add_argument("--sample", required=True, help="the sample folder")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a configuration value")
    p.add_argument("--steps", type=int, default=500, help="steps measured (after the warm-up steps)")
    p.add_argument("--search", action="store_true", help="with --checkpoint: both contacts search at the first step: fresh "
                   "lists, for comparison; needed when --set changes a search buffer (the checkpoint's lists are the old one's)")
    p.add_argument("--warmup", type=int, default=10, help="steps before the measured ones")
    p.add_argument("--rebalance", action="store_true", help="split the particles anew by their work after the warm-up "
                   "(as a run's rebalance every run.migrate_every steps), then warm up again")
    p.add_argument("--checkpoint", default=None, help="start from the state of this checkpoint of a run of the same test "
                   "(written on as many ranks), instead of the installation")
    p.set_defaults(func=_command, mpi=True)


def _command(args) -> int:
    from mpi4py import MPI

    from fdem import config
    from fdem.experiments.triaxial import SCHEMA
    from fdem.parallel.partition import abort_on_error

    comm = MPI.COMM_WORLD
    with abort_on_error(comm):
        sets = list(args.set) + [f'triaxial.sample="{args.sample}"']
        cfg = config.load(SCHEMA, args.config, sets, None)
        res = measure(cfg, args.steps, comm, args.checkpoint, args.warmup, args.search, args.rebalance)
    if res is not None:
        print(json.dumps(res))
    return 0
