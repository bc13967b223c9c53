"""The protocol of a physics object in the explicit loop (docs/architecture.md, "Force terms").

Every physics of a run -- the bulk, the cohesive elements, contact, platens, and the triaxial
test's membrane, pressure, servo platen and cylinder wall -- is a :class:`Term`. Its C++ side
(``kernel``, an ``fdem._kernels.core.ForceTerm``) computes node forces, work and energies in
the loop; its Python side tells the driver (:class:`fdem.run.driver.Run`) what it adds to the
stable time step, the history, the summary and the output fields, so that the driver has no
"is this physics present?" branch. A new physics is a new term: new files, no edit of the driver.
"""

from __future__ import annotations

import numpy as np


class Term:
    """Base class: a term with no C++ part and no output. Override what applies.

    name     key of the term (history columns, summary entries, energies)
    kernel   the C++ force term installed in the solver (None: nothing to install)
    """
    name = "term"
    kernel = None
    # MPI ranks (fdem.parallel): True for a term that every rank computes alike on shared nodes
    # (the membrane, the pressure on it); its energies are then booked by rank 0 only
    shared = False

    def omega2(self, mass: np.ndarray) -> float:
        """Bound of the squared highest frequency the term adds [1/s^2] (Weyl: the run adds
        the terms' bounds to the bulk's)."""
        if self.kernel is None:
            return 0.0
        return float(self.kernel.omega2_bound(np.ascontiguousarray(mass, dtype=float)))

    def columns(self, run, energies: dict) -> dict:
        """History columns at the current state; ``energies`` is ``run.solver.energies()``."""
        return {}

    def summary(self, run, rows: list[dict]) -> dict:
        """Summary entries at the end of a run (``rows``: the history)."""
        return {}

    def cell_fields(self, run) -> dict:
        """Per-cell output fields (ParaView) at the current state."""
        return {}

    def describe(self) -> str:
        """A few words for the command's report ("" = nothing to say)."""
        return ""

    def distribute(self, partition) -> "Term":
        """This term on one MPI rank of a distributed run (fdem.parallel.Partition): the term that
        computes this rank's share (often itself, told the partition). A term that cannot run
        on several ranks says so."""
        from fdem.errors import ConfigError

        if self.shared:
            return self
        raise ConfigError(f"the {self.name} term does not run on several MPI ranks yet (docs/parallel.md)")

    def migrate(self, run, old, new) -> "Term":
        """This term after particles moved between the MPI ranks (fdem.parallel.Partition old ->
        new, docs/parallel.md "Migration"). Collective: every rank calls it, in the run's term
        order, between steps. The default fits a term with no state of its own particles: the
        shared ones, and those whose distribute() returns themselves."""
        from fdem.errors import ConfigError

        out = self.distribute(new)
        if out is not self:
            raise ConfigError(f"the {self.name} term cannot follow particles to other MPI ranks (docs/parallel.md)")
        return out

    def particle_work(self, run) -> "np.ndarray | None":
        """This rank's share of the term's compute time per step, by particle of the run [s]
        ((n_particles,), an estimate from counts of what the term computes now, with costs
        measured on this machine; fdem.parallel.migration.work_weights sums it over the terms
        and the ranks, and a rebalance splits the particles by it). None: no cost that follows
        the particles (a shared term, or nothing in the loop)."""
        return None

    def resplit(self, run) -> None:
        """In a one-process run, at the steps where MPI ranks would migrate particles: what a
        migration does to this term when no particle moves (a contact term searches anew), so that
        1 and N ranks keep the same schedule. Default: nothing."""

    def energy(self) -> dict:
        """The kernel's share of Eq. (17): work, stored, fracture, friction [J]."""
        if self.kernel is None:
            return {"work": 0.0, "stored": 0.0, "fracture": 0.0, "friction": 0.0}
        return self.kernel.energy()


def kernel_params(struct, **fields):
    """A C++ parameter struct (e.g. ``_kernels.cohesive.Params()``) with its fields set by name:
    an unknown name is an error, not a silently ignored value."""
    for k, v in fields.items():
        if not hasattr(struct, k):
            raise AttributeError(f"{type(struct).__name__} has no field {k!r}")
        setattr(struct, k, v)
    return struct
