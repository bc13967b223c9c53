"""Particle blocks: where each particle's cells, nodes, CIEs and exterior facets sit in the
one-process numbering of a model, so that an MPI rank can mesh only its own particles and still
know every global number (docs/parallel.md, "Distributing the memory").

A sample is meshed hull by hull (fdem.geometry.meshing.generate_polyhedra: each hull alone in
its own gmsh model), and dolfinx 0.5 in one process keeps the order it is given. So in the
model of any set of particles (in increasing particle order)

- the cells, the nodes of the broken (DG) layout and of the merged (continuous) layout, the
  interior facets (the CIEs, in facet order) and the exterior facets of each particle are
  contiguous ranges, one particle after the other;
- each range holds, in the same order and with the same coordinates, lumped masses and facet
  tables, what the whole sample's model holds for that particle, shifted by the particle's
  offsets (verified in tests/parallel/test_particle_blocks.py).

ParticleBlocks keeps the per-particle counts of the whole model (gathered from the ranks that
meshed the particles: `ParticleBlocks.gather`) and turns a subset's local numbers into the
global ones (`global_indices`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KINDS = ("cells", "nodes", "cies", "ext")  # the numbered entities, one column each


def check_ids(ids, n_particles: int) -> np.ndarray:
    """The particle ids of a subset as int64: strictly increasing (a rank's particles in the
    global order, which is the order its mesh numbers them) and within 0..n_particles-1."""
    ids = np.asarray(ids)
    if ids.ndim != 1 or (ids.size and not np.issubdtype(ids.dtype, np.integer)):
        raise ValueError(f"particle ids must be a 1-D integer array, got {ids.dtype} {ids.shape}")
    ids = ids.astype(np.int64)
    if ids.size and (ids[0] < 0 or ids[-1] >= n_particles or np.any(np.diff(ids) <= 0)):
        raise ValueError(f"particle ids must increase strictly within 0..{n_particles - 1} "
                         f"(a subset in the global order), got {ids.tolist()[:8]}{'...' if ids.size > 8 else ''}")
    return ids


def particle_counts(particle_of_cell: np.ndarray, cell_nodes: np.ndarray, cie_particle: np.ndarray,
                    ext_particle: np.ndarray, n_particles: int) -> np.ndarray:
    """(n_particles, 4) int64: the cells, nodes, CIEs and exterior facets of each particle of
    a model (its local particles 0..n_particles-1). Raises ValueError if the model is not
    numbered particle by particle (a particle's entities not one range, the ranges not in
    particle order): its numbers could then not be told from the counts."""
    pc = np.asarray(particle_of_cell, dtype=np.int64)
    if pc.size and (pc.min() < 0 or pc.max() >= n_particles):
        raise ValueError("particle_of_cell names particles outside 0..n_particles-1")
    counts = np.zeros((n_particles, 4), dtype=np.int64)
    for col, (name, of) in enumerate((("cells", particle_of_cell), ("CIEs", cie_particle), ("exterior facets", ext_particle))):
        of = np.asarray(of, dtype=np.int64)
        if np.any(np.diff(of) < 0):
            raise ValueError(f"the {name} of the model are not numbered particle by particle")
        counts[:, (0, 2, 3)[col]] = np.bincount(of, minlength=n_particles)[:n_particles]
    first = np.concatenate([[0], np.cumsum(counts[:, 0])])
    lo = 0
    for p in range(n_particles):  # the nodes of particle p: one range, right after p-1's
        cn = cell_nodes[first[p]:first[p + 1]]
        if cn.size == 0:
            continue
        a, b = int(cn.min()), int(cn.max())
        if a != lo or np.unique(cn).size != b - a + 1:
            raise ValueError(f"the nodes of the model are not numbered particle by particle (particle {p})")
        counts[p, 1] = b - a + 1
        lo = b + 1
    return counts


def node_boxes(X: np.ndarray, cell_nodes: np.ndarray, particle_of_cell: np.ndarray, n_particles: int) -> np.ndarray:
    """(n_particles, 6): per particle, (lo, hi) of the reference positions of its cells' nodes."""
    box = np.empty((n_particles, 6))
    box[:, :3], box[:, 3:] = np.inf, -np.inf
    x = X[cell_nodes]  # (n_cells, nodes per cell, 3)
    np.minimum.at(box[:, :3], particle_of_cell, x.min(axis=1))
    np.maximum.at(box[:, 3:], particle_of_cell, x.max(axis=1))
    return box


def edge_length_sums(X: np.ndarray, cell_nodes: np.ndarray, particle_of_cell: np.ndarray, n_particles: int) -> np.ndarray:
    """(n_particles,): per particle, the sum of the 6 corner-edge lengths of each of its tets,
    correctly rounded (math.fsum: independent of the cells' order), so that the whole model's
    mean element size (l_e of Eq. 3-5) is the same whichever ranks hold the particles."""
    x = X[cell_nodes[:, :4]]
    i, j = np.triu_indices(4, 1)
    lengths = np.linalg.norm(x[:, i] - x[:, j], axis=2)  # (n_cells, 6)
    return per_particle(lengths, particle_of_cell, n_particles, math.fsum)


def per_particle(values: np.ndarray, particle: np.ndarray, n_particles: int, reduce) -> np.ndarray:
    """(n_particles,): reduce (math.fsum, min, ...) of the values (rows, one per entry of
    `particle`) of each particle, independent of their order when reduce is (fsum, min, max);
    a particle without values gets reduce([])."""
    values = np.asarray(values)
    order = np.argsort(particle, kind="stable")
    first = np.searchsorted(np.asarray(particle)[order], np.arange(n_particles + 1))
    return np.array([reduce(values[order[a:b]].ravel().tolist()) for a, b in zip(first[:-1], first[1:])], dtype=float)


@dataclass(frozen=True)
class ParticleBlocks:
    """The per-particle facts of the whole model: counts[p] = (cells, nodes, CIEs, exterior
    facets) of particle p; offsets[p] where they start in its numbering (offsets[n] = totals);
    edge_sum[p] its tets' summed edge lengths [m] (edge_length_sums; zeros if not given);
    box[p] = (lo, hi) of its nodes' reference positions [m] (node_boxes; NaN if not given)."""

    counts: np.ndarray
    edge_sum: np.ndarray | None = None
    box: np.ndarray | None = None

    def __post_init__(self):
        c = np.asarray(self.counts)
        if c.ndim != 2 or c.shape[1] != len(KINDS) or not np.issubdtype(c.dtype, np.integer) or np.any(c < 0):
            raise ValueError(f"counts must be a non-negative integer array (n_particles, {len(KINDS)}), got {c.dtype} {c.shape}")
        object.__setattr__(self, "counts", np.ascontiguousarray(c, dtype=np.int64))
        object.__setattr__(self, "offsets", np.vstack([np.zeros((1, len(KINDS)), dtype=np.int64), np.cumsum(self.counts, axis=0)]))
        e = np.zeros(len(c)) if self.edge_sum is None else np.asarray(self.edge_sum, dtype=float)
        if e.shape != (len(c),):
            raise ValueError(f"edge_sum must have one value per particle ({len(c)}), got shape {e.shape}")
        object.__setattr__(self, "edge_sum", e)
        b = np.full((len(c), 6), np.nan) if self.box is None else np.asarray(self.box, dtype=float)
        if b.shape != (len(c), 6):
            raise ValueError(f"box must be (n_particles, 6), got shape {b.shape}")
        object.__setattr__(self, "box", b)

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of all the particles' nodes [m]: the whole model's bounding box (exact: a
        min and a max, whichever ranks hold the particles)."""
        return self.box[:, :3].min(axis=0), self.box[:, 3:].max(axis=0)

    def mean_element_size(self, particles: np.ndarray | None = None) -> float:
        """l_e of Eq. (3)-(5): the mean over the tets of the particles (mask; None or none
        selected: all) of their mean corner-edge length [m]. Correctly rounded sums: the same
        value for any split of the particles over ranks."""
        sel = np.ones(self.n_particles, dtype=bool) if particles is None or not np.any(particles) else np.asarray(particles, dtype=bool)
        n = int(self.counts[sel, 0].sum())
        if n == 0:
            raise ValueError("no elements to take the mean element size over")
        return math.fsum(self.edge_sum[sel]) / (6.0 * n)

    @property
    def n_particles(self) -> int:
        return int(self.counts.shape[0])

    def total(self, kind: str) -> int:
        return int(self.offsets[-1, KINDS.index(kind)])

    def global_indices(self, kind: str, ids) -> np.ndarray:
        """(k,) int64: the global numbers of the `kind` entities of the model of the particles
        `ids` (increasing), in that model's order: local entity i is global_indices[i]."""
        ids = check_ids(ids, self.n_particles)
        col = KINDS.index(kind)
        start, n = self.offsets[ids, col], self.counts[ids, col]
        if not ids.size:
            return np.zeros(0, dtype=np.int64)
        # concatenated ranges start[j] .. start[j] + n[j] - 1, vectorised
        first_local = np.concatenate([[0], np.cumsum(n)[:-1]])
        return np.repeat(start - first_local, n) + np.arange(int(n.sum()), dtype=np.int64)

    @classmethod
    def gather(cls, comm, ids, part: "ParticleBlocks", n_particles: int) -> "ParticleBlocks":
        """The whole model's blocks from each rank's blocks `part` of its own particles `ids`
        (every particle on exactly one rank). Collective on comm."""
        ids = check_ids(ids, n_particles)
        if part.n_particles != len(ids):
            raise ValueError(f"{len(ids)} particle ids for blocks of {part.n_particles} particles")
        whole = np.full((n_particles, len(KINDS)), -1, dtype=np.int64)
        edge, box = np.zeros(n_particles), np.zeros((n_particles, 6))
        for r_ids, r_counts, r_edge, r_box in comm.allgather((ids, part.counts, part.edge_sum, part.box)):
            if np.any(whole[r_ids, 0] >= 0):
                raise ValueError("a particle was meshed on two ranks")
            whole[r_ids], edge[r_ids], box[r_ids] = r_counts, r_edge, r_box
        if np.any(whole[:, 0] < 0):
            raise ValueError(f"particles {np.flatnonzero(whole[:, 0] < 0).tolist()[:8]} were meshed on no rank")
        return cls(whole, edge, box)

    def rows(self, keep: np.ndarray) -> "ParticleBlocks":
        """The blocks of the particles `keep` (mask or increasing indices) only."""
        return ParticleBlocks(self.counts[keep], self.edge_sum[keep], self.box[keep])


class ParticleShare:
    """How a sample's particles are shared over the ranks when each rank builds a model of some
    of them (its own): the rank that owns each particle, and the gather of
    per-particle facts from their owners (build_breakable_model's `gather`). Without comm: one
    process, which owns every particle."""

    def __init__(self, owner: np.ndarray, comm=None):
        self.owner = np.ascontiguousarray(owner, dtype=np.int32)
        self.comm = comm
        self.rank = 0 if comm is None else int(comm.Get_rank())

    def __call__(self, ids, part: ParticleBlocks) -> ParticleBlocks:
        """The whole model's blocks from those of a model of the particles ids (collective)."""
        mine = self.owner[np.asarray(ids)] == self.rank
        if self.comm is None:
            if not mine.all() or len(ids) != len(self.owner):
                raise ValueError("one process must hold every particle")
            return part
        return ParticleBlocks.gather(self.comm, np.asarray(ids)[mine], part.rows(mine), len(self.owner))

    def per_particle(self, ids, values: np.ndarray) -> np.ndarray:
        """(n_particles, ...) every particle's row of `values` (one row per particle of ids),
        from the rank that owns it (collective)."""
        values = np.asarray(values)
        ids = np.asarray(ids)
        if self.comm is None:
            return values
        mine = self.owner[ids] == self.rank
        out = np.zeros((len(self.owner),) + values.shape[1:], dtype=values.dtype)
        for r_ids, r_vals in self.comm.allgather((ids[mine], values[mine])):
            out[r_ids] = r_vals
        return out


@dataclass(frozen=True)
class LocalNumbering:
    """Where a model of the particles `ids` (increasing) sits in the whole model `whole`, and
    how the particles are shared over the ranks (None: one process holds them all)."""

    ids: np.ndarray
    whole: ParticleBlocks
    share: ParticleShare | None = None

    @property
    def is_whole(self) -> bool:
        return len(self.ids) == self.whole.n_particles

    @property
    def own(self) -> np.ndarray:
        """(len(ids),) bool: which of this model's particles this rank owns (all in one process)."""
        if self.share is None:
            return np.ones(len(self.ids), dtype=bool)
        return self.share.owner[self.ids] == self.share.rank

    def gather_own(self, values: np.ndarray, particle: np.ndarray) -> np.ndarray:
        """The rows of `values` (one per entity of this model; `particle`: each entity's local
        particle) that belong to this rank's own particles, from every rank, concatenated in rank
        order (collective): every entity of the whole model once, each from its owner."""
        mine = np.asarray(values)[self.own[np.asarray(particle)]]
        if self.share is None or self.share.comm is None:
            return mine
        return np.concatenate(self.share.comm.allgather(mine))

    def extent(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the whole model's nodes [m]: its particles' (the blocks' boxes) and the
        nodes of no cell after them in this model's X (a membrane: every rank holds them)."""
        lo, hi = self.whole.extent()
        n_part = len(self.global_indices("nodes"))
        if n_part < len(X):
            lo, hi = np.minimum(lo, X[n_part:].min(axis=0)), np.maximum(hi, X[n_part:].max(axis=0))
        return lo, hi

    def per_particle(self, values: np.ndarray) -> np.ndarray:
        """(n_particles, ...) the whole sample's rows of a per-particle quantity of which this
        model has one row per particle (its own rows are the ones that count)."""
        if self.share is None:
            if not self.is_whole:
                raise ValueError("a model of some of the particles needs its ParticleShare to gather per-particle facts")
            return np.asarray(values)
        return self.share.per_particle(self.ids, values)

    def global_indices(self, kind: str) -> np.ndarray:
        """(k,) int64: the whole model's number of each of this model's `kind` entities."""
        return self.whole.global_indices(kind, self.ids)
