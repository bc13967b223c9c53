"""One simulation on several MPI ranks: the particles split over the ranks (docs/parallel.md).

The unit of distribution is the particle: cohesive elements never cross particles, so only
contact couples the ranks. Every rank builds the whole model (the same node, cell and CIE
numbers as a one-process run) and then keeps its own share of the work: the bulk cells and the
CIEs of its particles, and the contact couples with an element of its particles (computed on
ghost copies of the other ranks' elements near them, exchanged in C++ at every step). The
forces several ranks add to a shared object (a membrane node, a platen) are summed exactly in
C++, so that the positions are bitwise those of one process; the ranks' shares of the energies
and counts are summed here in rank order (reproducible for a given rank count).

    run = Run(model, terms, ..., comm=comm)   # comm: an mpi4py communicator; the Run splits the
                                              # particles (fdem.parallel.migration.bisection), each term distributes itself
"""

from __future__ import annotations

import contextlib

import numpy as np

from fdem import _kernels
from fdem.errors import ConfigError


def coordinate_bisection(points: np.ndarray, weights: np.ndarray, n_parts: int, axes: dict | None = None) -> np.ndarray:
    """Recursive coordinate bisection: the part (0 .. n_parts-1) of every point. Each step
    splits a set along the longest side of its points' box, at the point where the weight to the
    left reaches the share of the parts that go left (n_left / n of them), ties broken by the
    point's index: the same parts for the same input on any machine.

    axes: a dict {(first part, parts): axis} of the cuts. Empty, it is filled with the axes
    chosen; given filled, every cut keeps its axis and only moves (a repartition of moved points
    then hands over the points near the cuts, not most of them when a box's longest side changes)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    weights = np.asarray(weights, dtype=float).reshape(-1)
    if n_parts < 1:
        raise ConfigError(f"partition: the number of parts must be >= 1, got {n_parts}")
    if len(points) != len(weights):
        raise ConfigError(f"partition: {len(points)} points but {len(weights)} weights")
    if len(points) < n_parts:
        raise ConfigError(f"partition: {len(points)} particles cannot be split over {n_parts} ranks (at least one each)")
    if not np.all(weights > 0):
        raise ConfigError("partition: every particle's weight must be positive")
    part = np.zeros(len(points), dtype=np.int32)

    def split(idx: np.ndarray, first: int, n: int) -> None:
        if n == 1:
            part[idx] = first
            return
        n_left = n // 2
        p = points[idx]
        axis = int(np.argmax(np.ptp(p, axis=0)))
        if axes is not None:
            axis = axes.setdefault((first, n), axis)
        order = idx[np.lexsort((idx, p[:, axis]))]  # by coordinate, then index
        w = np.cumsum(weights[order])
        target = w[-1] * n_left / n
        k = int(np.searchsorted(w, target))  # the first k+1 points reach the target
        k = min(max(k + 1, n_left), len(order) - (n - n_left))  # every part keeps a point
        split(order[:k], first, n_left)
        split(order[k:], first + n_left, n - n_left)

    split(np.arange(len(points)), 0, n_parts)
    return part


class Partition:
    """The ranks of a run and the rank of every particle.

    comm      the mpi4py communicator of the run
    owner     (n_particles,) int32 rank of every particle
    kernel    the same communicator for the C++ terms (fdem._kernels.parallel.Communicator)
    cohesive  this rank's cohesive term, once the cohesive term has distributed itself (the
              contact reads its removals)
    """

    def __init__(self, comm, owner: np.ndarray, numbering=None):
        self.comm = comm
        self.rank = int(comm.Get_rank())
        self.size = int(comm.Get_size())
        self.owner = np.ascontiguousarray(owner, dtype=np.int32)
        if len(self.owner) and (self.owner.min() < 0 or self.owner.max() >= self.size):
            raise ConfigError(f"partition: particle ranks must lie in 0..{self.size - 1}")
        # the rank's model, when the ranks' models each hold their own particles
        # (fdem.parallel.blocks.LocalNumbering; kept also on a rank that happens to hold all,
        # so that every rank takes the same paths); None: every rank holds the whole model
        self.numbering = numbering
        ids = self.numbering.ids if self.numbering is not None else np.arange(len(self.owner))
        self.local_owner = np.ascontiguousarray(self.owner[ids])  # (the model's particles,) their ranks
        self.kernel = _kernels.parallel.Communicator(comm.py2f())
        self.axes: dict = {}  # the cuts' axes of the bisection that made `owner` (kept by a migration)
        self.cohesive = None
        self.cell_owner: np.ndarray | None = None  # (n_cells,) rank of every cell, set by the Run
        self.owned_nodes: np.ndarray | None = None  # (n_nodes,) bool: the nodes of this rank's cells
        self.shared_nodes: np.ndarray | None = None  # (n_nodes,) bool: nodes of no cell (a membrane), every rank's
        self.cie_cells: np.ndarray | None = None  # (n_cie, 2) the whole model's CIEs (their cells)
        self.n_cie = 0

    def node_flags(self) -> np.ndarray:
        """(n_nodes,) uint8 for the solver: 1 this rank's node, 2 shared (every rank's), 0 another's."""
        return np.where(self.owned_nodes, 1, np.where(self.shared_nodes, 2, 0)).astype(np.uint8)

    @property
    def distributed(self) -> bool:
        return self.size > 1

    def sum(self, value):
        """The sum over the ranks of a number or an array, added in rank order: the same on every
        rank (the run's energies, counts, ...)."""
        parts = self.comm.allgather(value)
        total = parts[0]
        for p in parts[1:]:
            total = total + p
        return total

    def node_numbers(self, n_nodes: int) -> tuple[np.ndarray, int]:
        """(the whole model's number of each of the rank's n_nodes nodes, the whole model's
        node count): the particles' nodes by the numbering, the nodes of no cell after them."""
        if self.numbering is None:
            return np.arange(n_nodes), n_nodes
        g = self.numbering.global_indices("nodes")
        n_whole = self.numbering.whole.total("nodes")
        return np.concatenate([g, n_whole + np.arange(n_nodes - len(g))]), n_whole + n_nodes - len(g)

    def collect(self, part, root: int | None = None):
        """Every rank's `part` in rank order: on every rank, or on `root` only (None elsewhere)."""
        return self.comm.allgather(part) if root is None else self.comm.gather(part, root=root)

    def gather_rows(self, nodes_mask: np.ndarray, values: np.ndarray, root: int | None = None) -> np.ndarray | None:
        """values (n_rows, ...) with every rank's own rows (nodes_mask on each rank) put together,
        on every rank (root: on that rank only, None on the others): the state of the whole
        model (for output; not at every step). Collective."""
        values = np.asarray(values)
        glob, n = self.node_numbers(len(values))
        parts = self.collect((glob[np.flatnonzero(nodes_mask)], values[nodes_mask]), root)
        if parts is None:
            return None
        out = np.zeros((n,) + values.shape[1:], dtype=values.dtype)
        out[glob] = values  # the rows of no rank's (nodes of no cell: alike on every rank)
        for idx, v in parts:
            out[idx] = v
        return out

    def gather_cells(self, values: np.ndarray, root: int | None = None) -> np.ndarray | None:
        """values (n_cells, ...) of the rank's model, every rank's own cells' rows put together
        by their global numbers, on every rank (root: on that rank only, None on the others;
        output, not at every step). Ranks holding the whole model each give their own cells'
        values and zero elsewhere: added over the ranks (on every rank). Collective."""
        values = np.asarray(values)
        if self.numbering is None:
            return self.sum(values)
        mine = self.cell_owner == self.rank
        g = self.numbering.global_indices("cells")
        parts = self.collect((g[mine], values[mine]), root)
        if parts is None:
            return None
        out = np.zeros((self.numbering.whole.total("cells"),) + values.shape[1:], dtype=values.dtype)
        for idx, v in parts:
            out[idx] = v
        return out


@contextlib.contextmanager
def abort_on_error(comm):
    """A failure on one rank of a distributed run ends the whole job (the other ranks would wait
    for it in the next exchange): the message, then MPI_Abort with exit code 2."""
    try:
        yield
    except BaseException as e:
        if comm.Get_size() > 1:
            print(f"[rank {comm.Get_rank()}] run aborted: {type(e).__name__}: {e}", flush=True)
            comm.Abort(2)
        raise
