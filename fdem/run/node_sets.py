"""Node sets with prescribed velocities (supports, moving caps): selected by a face of the
bounding box, some velocity components prescribed until a release time. A term of the run:
it reports the support reaction of every set and its mean displacement."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fdem.config.params import NamedTable, Param, Section, nonnegative, one_of
from fdem.errors import ConfigError
from fdem.physics.term import Term

AXES = "xyz"
SELECTORS = ("all", "x_min", "x_max", "y_min", "y_max", "z_min", "z_max")


def _components(v: str) -> str | None:
    return None if len(v) > 0 and set(v) <= set("xyz") else "must be letters of 'xyz'"


_components.text = 'letters of "xyz"'


def _positive_time(v) -> str | None:
    return None if v > 0 else "must be > 0"


_positive_time.text = '> 0'


BOUNDARY_SET = Section({
    "select": Param("z_min", doc='the nodes within depth of that face of the bounding box, or "all"', check=one_of(*SELECTORS)),
    "depth": Param(1e-3, "m", "selection depth", nonnegative),
    "components": Param("xyz", doc="which velocity components are prescribed", check=_components),
    "velocity": Param([0.0, 0.0, 0.0], "m/s", "the prescribed velocity"),
    "until": Param(math.inf, "s", "released (free) after this time", _positive_time),
}, doc="One prescribed-velocity node set.")


def boundary_table(initial: dict | None = None) -> NamedTable:
    return NamedTable(BOUNDARY_SET, doc="User-named node sets with prescribed velocities (fdem.run.node_sets).",
                      initial=initial or {})


def select_nodes(X: np.ndarray, select: str, depth: float) -> np.ndarray:
    """Indices of the nodes within `depth` of a face of the bounding box, or all nodes."""
    if select == "all":
        return np.arange(len(X))
    axis = AXES.index(select[0])
    coord = X[:, axis]
    if select.endswith("min"):
        return np.flatnonzero(coord <= coord.min() + depth)
    return np.flatnonzero(coord >= coord.max() - depth)


@dataclass(eq=False)  # compared by identity
class NodeSet:
    name: str
    nodes: np.ndarray
    components: list[int]
    velocity: np.ndarray
    until: float

    def dofs(self) -> np.ndarray:
        return (3 * self.nodes[:, None] + np.array(self.components)[None, :]).ravel()


class NodeSets(Term):
    """The prescribed node sets of a run (config table ``boundary``)."""
    name = "boundary"

    def __init__(self, X: np.ndarray, table: dict):
        self.X = X
        self.sets: list[NodeSet] = []
        for name, b in table.items():
            nodes = select_nodes(X, b["select"], b["depth"])
            if len(nodes) == 0:
                raise ConfigError(f"boundary.{name} selects no nodes (select = {b['select']}, depth = {b['depth']})")
            self.sets.append(NodeSet(name, nodes, [AXES.index(c) for c in b["components"]],
                                     np.asarray(b["velocity"], dtype=float), b["until"]))
        self.active: list[NodeSet] = []

    def apply(self, solver, t: float) -> None:
        """Prescribes the sets still active at time t."""
        dofs, vel = [], []
        self.active = [s for s in self.sets if t < s.until]
        for s in self.active:
            dofs.append(s.dofs())
            vel.append(np.tile(s.velocity[s.components], len(s.nodes)))
        d = np.concatenate(dofs).astype(np.int64) if dofs else np.zeros(0, np.int64)
        v = np.concatenate(vel) if vel else np.zeros(0)
        if len(np.unique(d)) != len(d):
            raise ConfigError("boundary sets overlap: a degree of freedom is prescribed twice")
        solver.set_prescribed(d, v)

    def distribute(self, partition) -> "NodeSets":
        """The sets' nodes of this rank (each rank prescribes the nodes it advances)."""
        import copy

        out = copy.copy(self)
        mine = partition.owned_nodes | partition.shared_nodes
        out.whole = getattr(self, "whole", self.sets)  # the sets of all the ranks (migrate)
        out.sets = [NodeSet(s.name, s.nodes[mine[s.nodes]], s.components, s.velocity, s.until) for s in out.whole]
        out.active = []
        return out

    def on_particles(self, in_cell: np.ndarray) -> bool:
        """True if a set prescribes nodes of bulk cells (in_cell: (n_nodes,) bool), which a
        migration would have to move between the ranks."""
        return any(len(s.nodes) and in_cell[s.nodes].any() for s in getattr(self, "whole", self.sets))

    def migrate(self, run, old, new) -> "NodeSets":
        """Node sets on the membrane (every rank's) follow no particle. Sets on particle nodes
        would have to move their prescribed dofs and reactions between the ranks: such a run
        does not migrate (Run: migrate_every = 0; fdem.parallel.migration.migrate refuses it)."""
        return self

    def release_times(self) -> list[float]:
        return sorted({s.until for s in self.sets if math.isfinite(s.until)})

    def reactions(self, solver, booked=None) -> dict:
        """Support reaction force [N] summed over each active node set, per axis. booked: (n_nodes,)
        bool, the nodes whose reactions count (an MPI rank's share; default all)."""
        r = np.asarray(solver.reaction)
        out, k = {}, 0
        for s in self.sets:
            f = np.zeros(3)
            if s in self.active:
                n = len(s.nodes) * len(s.components)
                rs = r[k:k + n].reshape(len(s.nodes), len(s.components))
                f[s.components] = (rs if booked is None else rs[booked[s.nodes]]).sum(axis=0)
                k += n
            out[s.name] = f
        return out

    def columns(self, run, e: dict) -> dict:
        """The sets' reactions and mean z displacements; on MPI ranks every rank's share, summed
        over the ranks (a shared node's by rank 0 only)."""
        part = run.partition
        booked = None if part is None else part.owned_nodes | (part.shared_nodes & (part.rank == 0))
        x = run.solver.x
        vals = []
        for f in self.reactions(run.solver, booked).values():
            vals.extend(f)
        for s in self.sets:
            mine = s.nodes if booked is None else s.nodes[booked[s.nodes]]
            vals.extend([float(np.sum(x[mine, 2] - self.X[mine, 2])), float(len(mine))])
        vals = run.sum(np.array(vals, dtype=float))
        row, k = {}, 0
        for s in self.sets:
            for i, a in enumerate(AXES):
                row[f"force_{s.name}_{a}_N"] = float(vals[k + i])
            k += 3
        for s in self.sets:
            row[f"disp_{s.name}_z_m"] = float(vals[k] / vals[k + 1]) if vals[k + 1] > 0 else math.nan
            k += 2
        return row
