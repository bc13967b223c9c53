"""The particles of a run over its MPI ranks as they move: the split by their current centroids
and the migration of the particles whose rank it changes, with their state (docs/parallel.md,
"Migration"). Functions of an fdem.run.driver.Run (its methods rebalance and migrate call
them); every one is collective on the run's ranks.
"""

from __future__ import annotations

import numpy as np

from fdem.errors import ConfigError, InternalError
from fdem.parallel.partition import Partition, coordinate_bisection
from fdem.physics import bulk as bulk_mod


def place(run, part: Partition) -> None:
    """The cells, nodes and CIEs of the ranks of a partition whose owner array is given."""
    part.cell_owner = part.local_owner[np.asarray(run.particles.particle_of_cell)]
    part.owned_nodes, part.shared_nodes = bulk_mod.node_ownership(run.model, part.cell_owner == part.rank)
    coh = run.term("cohesive")
    whole = coh.whole if coh is not None and coh.whole is not None else coh
    part.cie_cells = whole.cells if whole is not None else np.zeros((0, 2), np.int32)
    part.n_cie = len(part.cie_cells) if part.numbering is None else part.numbering.whole.total("cies")  # the whole model's


def centroids(run, x: np.ndarray | None = None) -> np.ndarray:
    """(n_particles, 3) the centroid of every particle: the mean over its tets of their vertices'
    mean, at positions x (default: the current ones) [m]; on MPI ranks (x None) each rank's own
    cells, summed over the ranks in rank order (the same on every rank)."""
    pc = np.asarray(run.particles.particle_of_cell)
    n = int(run.particles.n_particles)
    distributed = x is None and run.partition is not None
    keep = np.ones(len(pc), dtype=bool)
    if x is None:
        x = np.asarray(run.solver.x)
        if run.partition is not None:
            keep = run.partition.cell_owner == run.partition.rank
    centre = x[run.model.layout.cell_nodes[keep, :4]].mean(axis=1)
    count = np.bincount(pc[keep], minlength=n).astype(float)
    sums = np.stack([np.bincount(pc[keep], weights=centre[:, d], minlength=n) for d in range(3)], axis=1)
    if distributed:
        count, sums = run.sum(count), run.sum(sums)
    return sums / np.maximum(count, 1.0)[:, None]


def bisection(run, x: np.ndarray | None, n_parts: int, axes: dict | None = None) -> np.ndarray:
    """The rank of every particle: coordinate bisection of the centroids at x, weighted by the
    particles' tets, its cuts along `axes` (filled if empty)."""
    pc = np.asarray(run.particles.particle_of_cell)
    weights = np.bincount(pc, minlength=int(run.particles.n_particles)).astype(float)
    return coordinate_bisection(centroids(run, x), weights, n_parts, axes)


def work_weights(run) -> np.ndarray:
    """(n_particles,) the estimated compute time of every particle per step [s]: the terms'
    Term.particle_work (the bulk's tets, the CIEs, the contact couples by what their last update
    cost) summed over the terms and over the ranks in rank order, the same on every rank.
    Collective."""
    w = np.zeros(int(run.particles.n_particles))
    for t in run.terms:
        est = t.particle_work(run)
        if est is not None:
            w += est
    return run.sum(w)


def rebalance(run) -> int:
    """On MPI ranks: the coordinate bisection of the particles' current centroids, weighted by
    their estimated work (work_weights: late in a breakable run the fracture faces' contact
    couples crowd where the particles break; docs/parallel.md, "Balance"), its cuts along the
    axes of the first split; the particles whose rank it changes migrate. A migration makes the
    contact terms search anew, which changes the results in the last bits and then more (the
    search schedule matters a little: docs/parallel.md, "Migration"); so a one-process run
    searches here too (Term.resplit), and 1 and N ranks stay bitwise equal. The split itself
    changes no result. Returns how many particles moved."""
    if run.partition is None:  # the searches a migration makes, as on MPI ranks
        for t in run.terms[1:]:
            t.resplit(run)
        return 0
    owner = coordinate_bisection(centroids(run), work_weights(run), run.partition.size, dict(run.partition.axes))  # the first split's cut axes
    moved = int(np.sum(owner != run.partition.owner))
    migrate(run, owner)  # also when none moves: the same searches as on any rank count
    return moved


def migrate(run, owner: np.ndarray, before_load: bool = False) -> None:
    """The particles go to the ranks `owner` (n_particles,) with their state: the nodes'
    positions, velocities and load reference, the CIEs' damage and energies, the contact
    couples' friction springs (each term's Term.migrate). Between steps; the run continues as
    if nothing had moved (a search follows on every rank). before_load: the state is about to be
    replaced (a checkpoint's restore): only the layout of the ranks is made."""
    from fdem.run.node_sets import NodeSets

    old = run.partition
    if old is None:
        raise ConfigError("migrate: this run is not split over MPI ranks")
    if old.numbering is not None:
        raise ConfigError("migrate: the ranks' models hold some of the particles each; their migration is not done yet "
                          "(docs/parallel.md, \"Distributing the memory\"): run.migrate_every = 0")
    if run.node_sets is not None and run.node_sets.on_particles(~old.shared_nodes):  # before any term has moved
        raise ConfigError("boundary node sets on particles cannot follow them to other MPI ranks (docs/parallel.md, \"Migration\")")
    solver = run.solver
    if not before_load and solver.terms_current:
        raise InternalError("migrate: this step's forces are computed already; migrate before them (a run's first action)")
    full = [old.gather_rows(old.owned_nodes, np.asarray(a)) for a in (solver.x, solver.v_half, solver.x_ref_load)]
    new = Partition(old.comm, owner)
    new.axes = old.axes
    place(run, new)
    installed = [t for t in run.terms[1:] if t.kernel is not None]
    run.terms = [run.model] + [t.migrate(run, old, new) for t in run.terms[1:]]
    run.node_sets = next((t for t in run.terms if isinstance(t, NodeSets)), None)
    blocks = [bulk_mod.block_of_cells(run.model, new.cell_owner == new.rank)]
    solver.redistribute(blocks, new.node_flags(), new.rank == 0, *[np.ascontiguousarray(a, dtype=float) for a in full],
                        before_load=before_load)
    now = [t for t in run.terms[1:] if t.kernel is not None]
    if len(now) != len(installed):
        raise InternalError("migrate: a term lost or gained its kernel")
    for k, (a, b) in enumerate(zip(installed, now)):
        if a.kernel is not b.kernel:
            solver.replace_term(k, b.kernel)
    run.partition = new
    run.migrations += 1
