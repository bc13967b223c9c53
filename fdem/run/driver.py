"""The driver of explicit runs: a bulk model and its force terms (fdem.physics), the C++ solver,
and a protocol of stages and periodic actions (fdem.run.stages) that records the energy
history, writes ParaView frames, releases node sets, ... and stops with a clear message when
the run goes unstable. Doc: docs/architecture.md.

    run = Run.from_config(cfg)                       # the generic run of fdem elastic / breakage / contact
    summary = run.run("results/x", [Stage("load", duration=T)])

Experiments (fdem.experiments) build their own terms and protocols on the same class.
"""

from __future__ import annotations

import math
import os
import time as wallclock
from pathlib import Path
from typing import Callable

import numpy as np

from fdem import _kernels
from fdem.analysis import fragments
from fdem.config.params import Param, Section, at_least, finite, interval, nonnegative, one_of, positive
from fdem.errors import ConfigError, FdemError, InstabilityError
from fdem.geometry import meshing
from fdem.parallel import migration
from fdem.physics import bulk as bulk_mod
from fdem.physics import contact as contact_mod
from fdem.physics.term import Term
from fdem.run import output, time_step
from fdem.run.node_sets import NodeSets
from fdem.run.stages import At, Every, Stage
from fdem.run.status import STATUS_MINUTES, StatusLog

TIME = Section({
    "duration": Param(1e-3, "s", "simulated time", positive, "chosen (the elastic demo)"),
    "dt": Param(0.0, "s", "time step; 0 = safety x the stable estimate", nonnegative,
                "the paper used 1e-7 s (Sect. 3)"),
    "safety": Param(0.8, "-", "fraction of the stable time step", interval(0.0, 1.0, True, False),
                    "central differences are stable below 2/omega_max"),
    "step_estimate": Param("assembled", doc="how omega_max is estimated: 'assembled' (Lanczos on the assembled bulk, CIE, "
                           "contact and wall stiffness) or 'bounds' (element bound + every term's bound)",
                           check=one_of("assembled", "bounds"), source="ours (fdem.run.time_step, docs/performance.md)"),
}, doc="Time integration (fdem.run.driver): explicit central differences.")

DAMPING = Section({
    "mass": Param(0.0, "1/s", "mass-proportional damping c in F = -c M v; 0 = off", nonnegative,
                  'paper Sect. 5.4: "damping coefficient is 0"'),
    "bulk_viscosity": Param(0.0, "-", "linear bulk viscosity b1 (fraction of critical, Abaqus-like); 0 = off", nonnegative,
                            "off, as the paper"),
}, doc="Damping (fdem.run.driver: mass damping; fdem.physics.bulk: bulk viscosity).")


def _check_output(o: dict, cfg: dict) -> None:
    if o["history_interval"] < 0:
        raise ConfigError("output.history_interval must be >= 0")


OUTPUT = Section({
    "history_interval": Param(0.0, "s", "time between history rows; 0 = duration / 200", finite),
    "field_interval": Param(0.0, "s", "time between ParaView frames; 0 = duration / 10; negative = no frames", finite),
    "progress": Param(True, doc="progress bar on long runs"),
}, doc="Output of a run (fdem.run.output).", validate=_check_output)

RUN = Section({
    "seed": Param(0, "-", "random seed (strength sampling, sample generation)", at_least(0)),
    "threads": Param(0, "-", "OpenMP threads; 0 = all cores", at_least(0)),
    "migrate_every": Param(20000, "steps", "every this many steps the particles of a run on MPI ranks are split anew by "
                           "their current centroids and those whose rank changes migrate with their state; the contact "
                           "searches then, in one process too, so that 1 and N ranks give the same results "
                           "(docs/parallel.md, \"Migration\"); 0 = never", at_least(0)),
    "rank_model": Param("whole", "-", "on MPI ranks, what each rank's model holds: \"whole\" = the whole model (the "
                        "particles migrate, run.migrate_every); \"own\" = each rank meshes and holds only its own particles, "
                        "and the other ranks' contact elements near them come as ghost copies at every search (the split "
                        "is kept); fdem triaxial only (docs/parallel.md, \"Ghost elements\")", one_of("whole", "own")),
}, doc="Run control.")

LOADING = Section({
    "gravity": Param([0.0, 0.0, 0.0], "m/s^2", "gravitational acceleration", finite),
}, doc="Body forces.")


def refuse_own_models(cfg: dict, command: str) -> None:
    """run.rank_model = "own" is fdem triaxial's (docs/parallel.md): one clear error elsewhere."""
    if cfg.get("run", {}).get("rank_model", "whole") != "whole":
        raise ConfigError(f"{command}: run.rank_model = \"own\" (ranks that each hold their own particles) is for fdem triaxial "
                          "only; set run.rank_model = \"whole\"")


def set_threads(n: int) -> int:
    n = n or os.cpu_count() or 1
    _kernels.set_num_threads(n)
    return n


def energy_residual(e: dict) -> float:
    """Relative balance residual (Eq. 17 integrated): (W + E0 - E_s - E_k - E_diss) / scale,
    E_diss = damping + fracture E_d + friction E_f, scale = |W| + E0 (the energy put into the
    system), so a free vibration is measured too."""
    scale = abs(e["W"]) + abs(e["E0"])
    gap = e["W"] + e["E0"] - e["Es"] - e["Ek"] - e["Edamp"] - e.get("Ed", 0.0) - e.get("Ef", 0.0)
    return gap / scale if scale > 0 else 0.0


def residual_max(rows: list[dict]) -> float:
    """Largest |balance residual| over a history, from the row where |W| reached 1 % of its
    largest value on (before that, W and E_0 may be ~1e-20 J and their ratio means nothing); all
    rows when no work is done (a free vibration, measured against E_0)."""
    W = np.abs([r["W_J"] for r in rows])
    res = np.abs([r["energy_residual"] for r in rows])
    loaded = W >= 0.01 * W.max() if W.max() > 0 else np.ones(len(rows), dtype=bool)
    return float(res[loaded].max())


class Run:
    """An explicit run: the bulk model, its force terms, the solver, the protocol.

    model     fdem.physics.bulk.BulkModel (also the first term)
    terms     the other terms, in the order they compute (cohesive before contact: the
              contact reads this step's CIE removals); None entries are dropped
    time      the config section ``time`` (dt, safety, step_estimate; missing keys: defaults);
              damping the section ``damping``
    gravity   [m/s^2]; node_sets an fdem.run.node_sets.NodeSets (or None)
    comm      an mpi4py communicator of several ranks: the particles split over them
              (fdem.parallel.partition, docs/parallel.md); None or one rank: one process
    migrate_every  on MPI ranks: every this many steps the particles are split anew by their
              current centroids and those that change rank migrate (Run.migrate); 0 = never
    """

    def __init__(self, model: bulk_mod.BulkModel, terms: list, *, time: dict, damping: dict,
                 gravity=(0.0, 0.0, 0.0), threads: int = 0, node_sets: NodeSets | None = None, name: str = "run",
                 comm=None, migrate_every: int = 0):
        self.name = name
        self.threads = set_threads(threads)
        self.model = model
        self.particles = model.particles
        self.node_sets = node_sets
        self.terms: list[Term] = [model] + [t for t in terms if t is not None] + ([node_sets] if node_sets else [])
        time = {**TIME.defaults(), **time}  # a partial section takes the defaults for the rest
        self.solver = bulk_mod.make_solver(model, 0.0, extra=self.terms[1:])
        numbering = getattr(model, "numbering", None)
        # the ranks' models each hold some of the particles (their own), as every rank was told
        some = numbering is not None and numbering.share is not None
        if not some:  # the whole model's step, the same on every rank (a rank's model of some particles: below, from the ranks')
            self.step_estimate = time_step.estimate(model, self.terms[1:], self.solver, time["step_estimate"])
        # MPI ranks (fdem.parallel): the time step above is the whole model's, the same on every
        # rank; the solver then keeps this rank's cells, and every term its own share
        self.partition = None
        self.migrate_every = int(migrate_every)
        if node_sets is not None and node_sets.on_particles(bulk_mod.nodes_of_cells(model)):
            self.migrate_every = 0  # prescribed particle nodes keep their rank: no migration (and the same searches on any rank count)
        self.comm = comm  # an MPI-capable run (also of one rank): its search schedule is that of any rank count
        self.migrations = 0  # migrations of the run (a resumed run: since it began; checkpointed)
        if some and (comm is None or comm.Get_size() < 2):
            raise ConfigError("run: the model holds some of the particles; it runs on the MPI ranks that hold the others")
        if some:  # such runs keep their first split (their particles' migration is not done)
            self.migrate_every = 0
        if comm is not None and comm.Get_size() > 1:  # the particles over the ranks of comm
            from fdem.parallel.partition import Partition

            axes: dict = {}
            owner = numbering.share.owner if some else migration.bisection(self, model.layout.X, int(comm.Get_size()), axes)
            self.partition = Partition(comm, owner, numbering if some else None)
            self.partition.axes = axes
        if self.partition is not None:
            part = self.partition
            migration.place(self, part)
            self.terms = [model] + [t.distribute(part) for t in self.terms[1:]]
            self.node_sets = next((t for t in self.terms if isinstance(t, NodeSets)), None)
            self.solver = bulk_mod.make_solver(model, 0.0, extra=self.terms[1:], cells=part.cell_owner == part.rank)
            self.solver.set_owned_nodes(part.node_flags(), part.rank == 0)  # the shared nodes' energies: booked by rank 0
            installed = [t for t in self.terms[1:] if t.kernel is not None]
            for k, t in enumerate(installed):
                if t.shared and part.rank != 0:
                    self.solver.set_term_weight(k, 0.0)
            if some:
                self.step_estimate = time_step.estimate(model, self.terms[1:], self.solver, time["step_estimate"], part)
        self.dt_stable = bulk_mod.critical_step(self.step_estimate.omega2, model.bulk_viscosity)
        dt_user = time["dt"]
        if dt_user > self.dt_stable:
            raise ConfigError(f"time.dt = {dt_user:.3e} s exceeds the stable time step {self.dt_stable:.3e} s "
                              f"(2/omega_max of the system); use time.dt <= {self.dt_stable:.3e} or 0 for automatic")
        self.dt = dt_user if dt_user > 0 else time["safety"] * self.dt_stable
        self.solver.dt = self.dt
        self.solver.mass_damping = damping["mass"]
        g = np.asarray(gravity, dtype=float)
        self.solver.set_loads(model.mass[:, None] * g[None, :])
        if self.node_sets is not None:
            self.node_sets.apply(self.solver, 0.0)  # on MPI ranks the rank's own share of the sets (distribute)
        self.solver.initialise()
        self._joined = None
        self._whole: dict = {}  # whole_model(root): the gathered whole model, by root
        self._scratch: dict[str, Path] = {}  # MPI ranks other than 0: out_dir -> scratch folder (output_folder)
        self.rows: list[dict] = []
        self.stop_reason = ""
        self._end_stage = False
        self.row_view: Callable | None = None  # an experiment's ordering of the history columns
        self.advance_wall = 0.0  # wall time inside solver.advance (C++), the rest is Python
        self.status_seconds = 60.0 * STATUS_MINUTES  # a status line this often without a progress bar (None: never)
        self.status_label = ""  # names the run in those lines: its output folder (run())
        # the terms' compute inside those advances (the solver's term_seconds also count the
        # computes outside them, at set-up and history rows: cost_split books those out of Python)
        self.advance_term_seconds: dict[str, float] = {}

    # --- construction from a configuration -------------------------------------------------------
    @classmethod
    def from_config(cls, cfg: dict, particles=None, name: str = "run", comm=None, share=None) -> "Run":
        """The generic run of a configuration: the mesh, the bulk (with cohesive elements if
        cohesive.enabled), contact and platens (contact.enabled), node sets (boundary), gravity.
        comm: an mpi4py communicator of several ranks to split the particles over (fdem.parallel).
        share: an fdem.parallel.blocks.ParticleShare on comm when `particles` holds some of a
        sample's particles (this rank's own: fdem.parallel.local_model)."""
        set_threads(cfg["run"]["threads"])  # the set-up's own loops use the run's threads too
        refuse_own_models(cfg, name)
        particles = particles if particles is not None else meshing.build_particles(cfg["mesh"])
        damping = cfg["damping"]
        coh = cfg.get("cohesive", {"enabled": False})
        cohesive = None
        if share is not None and not coh["enabled"]:
            raise ConfigError("run: a model of some of the particles is built with cohesive.enabled = true (its numbering)")
        if coh["enabled"]:
            model, cohesive = bulk_mod.build_breakable_model(particles, cfg["mesh"]["order"], cfg["material"], coh,
                                                             seed=cfg["run"]["seed"], bulk_viscosity=damping["bulk_viscosity"],
                                                             gather=share)
        else:
            model = bulk_mod.build_bulk_model(particles, cfg["mesh"]["order"], cfg["material"],
                                              broken=cfg["mesh"]["layout"] == "broken", bulk_viscosity=damping["bulk_viscosity"])
        contact = platens = None
        con = cfg.get("contact", {"enabled": False})
        if con["enabled"]:
            contact = contact_mod.build_contact(model, particles, con, cfg.get("platens", {}), cohesive,
                                                phi_f_deg=cfg["cohesive"]["phi_f_deg"] if "cohesive" in cfg else 30.0)
            platens = contact.platens
        if share is not None and cfg.get("boundary"):
            raise ConfigError("run: [boundary] node sets select by the model's box; on ranks that each hold some of the "
                              "particles they are not done yet (docs/parallel.md)")
        sets = NodeSets(model.layout.X, cfg.get("boundary", {}))
        return cls(model, [cohesive, contact, platens], time=cfg["time"], damping=damping,
                   gravity=cfg.get("loading", {}).get("gravity", (0.0, 0.0, 0.0)), threads=cfg["run"]["threads"],
                   node_sets=sets, name=name, comm=comm, migrate_every=cfg["run"]["migrate_every"])

    # --- MPI ranks: the split and migration (fdem/parallel/migration.py) -------------------------
    def rebalance(self) -> int:
        """The particles split anew by their current centroids, and migrated (on MPI ranks; in
        one process the same searches): fdem.parallel.migration.rebalance. Collective."""
        return migration.rebalance(self)

    def migrate(self, owner: np.ndarray, before_load: bool = False) -> None:
        """The particles to the ranks `owner`, with their state: fdem.parallel.migration.migrate."""
        migration.migrate(self, owner, before_load)

    def term(self, name: str):
        """The term of that name, or None."""
        return next((t for t in self.terms if t.name == name), None)

    @property
    def cohesive(self):
        return self.term("cohesive")

    @property
    def contact(self):
        return self.term("contact")

    @property
    def step(self) -> int:
        return int(self.solver.steps_done)

    def cost_split(self, wall: float) -> dict:
        """Wall time [s] of this process's run: each term's compute (timed in C++; also the computes
        at history rows, which the next step reuses), the bulk forces with the node update (the rest
        of the C++ advances) and Python (the rest of the wall time). The parts add up to wall."""
        terms = {k: float(v) for k, v in self.solver.term_seconds.items()}
        inside = sum(self.advance_term_seconds.values())
        return {"terms": terms, "bulk_and_update": self.advance_wall - inside,
                "python": wall - self.advance_wall - (sum(terms.values()) - inside)}

    def whole_counts(self) -> tuple[int, int, int]:
        """(cells, nodes, particles) of the whole model, also on ranks that each hold some of it."""
        num = self.partition.numbering if self.partition is not None else None
        if num is None:
            return int(self.model.n_cells), int(self.model.layout.n_nodes), int(self.particles.n_particles)
        _, n_nodes = self.partition.node_numbers(self.model.layout.n_nodes)
        return num.whole.total("cells"), int(n_nodes), num.whole.n_particles

    def describe(self) -> str:
        """One line on the model: the terms that the run has (on ranks that each hold some of
        the particles: this rank's model), the time step."""
        parts = [d for d in (t.describe() for t in self.terms) if d]
        parts.append(f"dt = {self.dt:.3e} s (stable {self.dt_stable:.3e} s), {self.threads} threads")
        return ", ".join(parts)

    # --- state -----------------------------------------------------------------------------------
    def sum(self, value):
        """The sum over the MPI ranks of a rank's share (a number or an array), in rank order;
        the value itself in a one-process run."""
        return value if self.partition is None else self.partition.sum(value)

    def min(self, value: float) -> float:
        """The smallest of the ranks' values (the value itself in a one-process run)."""
        return value if self.partition is None else min(self.partition.comm.allgather(value))

    def energies(self) -> dict:
        """The solver's energies (Eq. 17), of the whole model (summed over the ranks)."""
        e = self.solver.energies()
        if self.partition is None:
            return e
        keys = ("W", "Es", "Ek", "Edamp", "Ed", "Ef", "E0")
        total = self.partition.sum(np.array([e[k] for k in keys], dtype=float))
        return {**e, **{k: float(v) for k, v in zip(keys, total)}}

    def positions(self, root: int | None = None) -> np.ndarray | None:
        """The current node positions (n_nodes, 3) of the whole model on every rank (root: on
        that rank only, None on the others). Collective on MPI ranks."""
        x = self.solver.x
        return x if self.partition is None else self.partition.gather_rows(self.partition.owned_nodes, x, root=root)

    def velocities(self) -> np.ndarray:
        """The full-step node velocities (n_nodes, 3) of the whole model (on every rank)."""
        v = self.solver.v
        return v if self.partition is None else self.partition.gather_rows(self.partition.owned_nodes, v)

    def broken_cie(self) -> np.ndarray:
        """The removal flag of every CIE of the whole model (its numbering), on every rank."""
        coh = self.cohesive
        if coh is None:
            return np.zeros(0, dtype=bool)
        if self.partition is None:
            return coh.broken
        out = np.zeros(self.partition.n_cie, dtype=bool)
        num = self.partition.numbering  # a model of some particles: its CIEs by the whole model's numbers
        mine = coh.global_index if num is None else num.global_indices("cies")[coh.global_index]
        for idx, b in self.partition.comm.allgather((mine, coh.broken)):
            out[idx] = b
        return out

    def history_row(self) -> dict:
        e = self.energies()
        row = {"time_s": self.solver.time, "steps": self.solver.steps_done, "W_J": e["W"], "Es_J": e["Es"],
               "Ek_J": e["Ek"], "Edamp_J": e["Edamp"], "energy_residual": energy_residual(e)}
        for t in self.terms:
            row.update(t.columns(self, e))
        return self.row_view(row) if self.row_view else row

    def check_health(self, row: dict) -> None:
        vals = [row[k] for k in ("W_J", "Es_J", "Ek_J")]
        if not all(math.isfinite(v) for v in vals):
            raise InstabilityError(f"energies became non-finite at t = {row['time_s']:.4e} s")
        e = self.energies()
        scale = abs(e["W"]) + abs(e["E0"])
        if e["Es"] + e["Ek"] > 10.0 * scale + 1e-300 and abs(row["energy_residual"]) > 1.0:
            raise InstabilityError(f"energy blow-up at t = {row['time_s']:.4e} s (E_s + E_k = {e['Es'] + e['Ek']:.3e} J "
                                   f"against {scale:.3e} J put in): the time step is above the stability limit")

    def cell_fields(self) -> dict:
        """The terms' per-cell fields of the whole model; on MPI ranks each term gives its own
        cells' values (Partition.gather_cells puts them together)."""
        out = {}
        for t in self.terms[1:]:
            out.update({k: v if self.partition is None else self.partition.gather_cells(v) for k, v in t.cell_fields(self).items()})
        if self.cohesive is not None:
            out["fragment"] = self.fragment_labels(self.broken_cie()).astype(np.int32)
        return out

    def fragment_labels(self, broken: np.ndarray) -> np.ndarray:
        """Fragment of every cell for the removed-CIE flags ``broken``: cells connected through
        intact CIEs or shared nodes (the cells of an unbreakable, continuous particle are one piece).
        On ranks that each hold some of the particles: collective (the whole model, gathered once)."""
        if self.partition is not None and self.partition.numbering is not None:
            return self.whole_model().fragment_labels(broken)  # the whole model's cells (gathered once)
        if self._joined is None:
            self._joined = fragments.node_sharing_pairs(self.model.layout.cell_nodes)
        coh = self.cohesive
        cie_cells = coh.cells if coh is not None else np.zeros((0, 2), np.int32)
        if self.partition is not None and coh is not None:
            cie_cells = self.partition.cie_cells  # the whole model's, as `broken`
        pairs = np.concatenate([np.asarray(cie_cells, dtype=np.int64).reshape(-1, 2), self._joined])
        cut = np.concatenate([np.asarray(broken, dtype=bool), np.zeros(len(self._joined), dtype=bool)])
        return fragments.fragment_labels(self.model.n_cells, pairs, cut)

    def whole_model(self, root: int | None = None):
        """The whole model's reference geometry and topology (fdem.parallel.whole_model), on every
        rank. On MPI ranks that each hold some of the particles it is gathered (collective the
        first time for each root, on every rank alike) and kept, on every rank or, with root, on
        that rank only (None on the others): call it at the end of a run, for its output."""
        if root not in self._whole:
            from fdem.parallel import whole_model

            self._whole[root] = whole_model.of_run(self, self.particles, root=root)
        return self._whole[root]

    def _frame(self, view) -> tuple | None:
        """(X, x, v, cell fields) of the whole model for a ParaView frame. On ranks that each hold
        some of the particles they are gathered on rank 0 only (collective; None on the others,
        which write no frame); else every rank has them, as before."""
        part = self.partition
        if part is None or part.numbering is None:
            return self.model.layout.X if view is None else view.X, self.positions(), self.velocities(), self.cell_fields()
        root = part.rank == 0
        x = part.gather_rows(part.owned_nodes, self.solver.x, root=0)
        v = part.gather_rows(part.owned_nodes, self.solver.v, root=0)
        cells = {}
        for t in self.terms[1:]:
            cells.update({k: part.gather_cells(a, root=0) for k, a in t.cell_fields(self).items()})
        broken = self.broken_cie() if self.cohesive is not None else None  # every rank (1 byte per CIE)
        if not root:
            return None
        if broken is not None:
            cells["fragment"] = view.fragment_labels(broken).astype(np.int32)
        return view.X, x, v, cells

    # --- the protocol ----------------------------------------------------------------------------
    def end_stage(self, reason: str = "") -> None:
        """Called by an action: the current stage ends after this round of actions."""
        self._end_stage = True
        if reason:
            self.stop_reason = reason

    def history_action(self, every: int, writer: output.HistoryWriter, observers: list[Callable] = ()) -> Every:
        """Writes a history row every `every` steps (and at stage ends); then calls every
        observer(run, row), which may end the stage."""
        def record(run):
            row = run.history_row()
            run.check_health(row)
            writer.write(row)
            run.rows = writer.rows
            for obs in observers:
                obs(run, row)
        return Every(every, record, "history")

    def fields_action(self, every: int, series: output.FieldSeries | None, pvd, view=None) -> Every:
        """Writes a ParaView frame every `every` steps. view: on ranks that each hold some of the
        particles, the whole model gathered on rank 0 (series and view None on the others)."""
        def write(run):  # the whole model's mesh and fields (gathered on MPI ranks)
            frame = run._frame(view)
            if series is not None and frame is not None:
                series.write(run.solver.time, *frame)
                pvd.write_text(series.pvd_text())
        return Every(every, write, "fields")

    def migration_actions(self) -> list:
        """In a run that can be split over MPI ranks (comm given, one rank too): Run.rebalance
        every migrate_every steps (a round whose forces are already computed, after a stage's
        set-up, leaves it to the next)."""
        if self.comm is None or self.migrate_every <= 0:  # not an MPI-capable run, or never
            return []

        def rebalance(run):
            if run.step > 0 and not run.solver.terms_current:
                run.rebalance()
        return [Every(self.migrate_every, rebalance, "migrate", at_end=False)]

    def release_actions(self, before: float = math.inf) -> list:
        """The release of the node sets at their `until` times (those before time `before`)."""
        if self.node_sets is None:
            return []
        out = []
        for until in self.node_sets.release_times():
            if until >= before:
                continue
            step = int(math.ceil(until / self.dt - 1e-9))
            out.append(At(step, lambda run: run.node_sets.apply(run.solver, run.solver.time + 0.5 * run.dt), "release"))
        return out

    def execute(self, stages: list[Stage], actions: list, progress: bool | None = None, resume: dict | None = None,
                last_actions: list = (), between_stages: Callable | None = None) -> None:
        """Runs the stages in order with the run's actions (and each stage's own), then
        `last_actions` in every round (checkpoints: they see the round complete).
        between_stages(run, k) is called after stage k-1 ended and before stage k begins.

        resume (from a checkpoint): {"stage": k, "started_at": step or None, "skip_round": bool}
        continues stage k (begun at step started_at; None: stage k has not begun, its enter
        runs), without firing again the round of actions at the current step if skip_round."""
        from tqdm import tqdm

        total = sum(s.length(self.dt) or 0 for s in stages)
        bar = tqdm(total=total, unit="step", disable=(None if progress is None else not progress), desc="fdem", leave=False)
        # without the bar (a log): a line every few minutes, from the process that writes the run
        log = (StatusLog(self.status_seconds, label=self.status_label) if progress is False and self.writes_output
               and self.status_seconds is not None else None)
        first = int(resume["stage"]) if resume else 0
        try:
            for k in range(first, len(stages)):
                stage = stages[k]
                self.stage, self.stage_index = stage, k
                resumed = resume is not None and k == first and resume.get("started_at") is not None
                skip_round = resumed and bool(resume.get("skip_round"))
                if not resumed and stage.skip is not None and stage.skip(self):
                    continue
                if not resumed:
                    if k > first or resume is None:
                        if between_stages is not None and k > 0:
                            between_stages(self, k)
                    self.stage_started_at = self.step
                    if stage.enter:
                        stage.enter(self)
                else:
                    self.stage_started_at = int(resume["started_at"])
                length = stage.length(self.dt)
                end = self.stage_started_at + length if length is not None else math.inf
                acts = list(actions) + list(stage.actions) + list(last_actions)
                self._end_stage = False
                while True:
                    step = self.step
                    final = step >= end
                    if not skip_round:
                        for a in acts:
                            if a.due(step) or (a.at_end and (final or self._end_stage)):
                                a.fn(self)
                                final = final or self._end_stage
                    skip_round = False
                    if final or self._end_stage:
                        break
                    nxt = min([end] + [a.next_step(step) for a in acts])
                    if not math.isfinite(nxt):
                        raise ConfigError(f"stage {stage.name!r} has no end: give it steps, a duration or max_steps")
                    t_adv, before = wallclock.perf_counter(), dict(self.solver.term_seconds)
                    self.solver.advance(int(nxt) - step)
                    self.advance_wall += wallclock.perf_counter() - t_adv
                    for name, v in self.solver.term_seconds.items():  # the terms' share of this advance only
                        self.advance_term_seconds[name] = self.advance_term_seconds.get(name, 0.0) + float(v - before.get(name, 0.0))
                    bar.update(int(nxt) - step)
                    if log is not None:
                        log.update(stage.name, k, len(stages), self.step, self.stage_started_at, end)
                if stage.exit:
                    stage.exit(self)
        finally:
            bar.close()

    def run(self, out_dir, stages: list[Stage], history_every: int, field_every: int = 0, observers: list[Callable] = (),
            progress: bool | None = None, config_text: str | None = None, finalize: Callable | None = None,
            command: str | None = None, title: str | None = None, checkpoints=None, resume=None) -> dict:
        """Runs the stages and writes the output folder (config.toml, history.csv, energy.png,
        fields, summary.json last): a history row every `history_every` steps and at stage ends,
        ParaView frames every `field_every` steps (0: none), node-set releases; observers see
        every row; finalize(run, folder, summary) adds figures and entries before summary.json.

        checkpoints: an fdem.run.checkpoint.Policy (None: no checkpoints); resume: a Checkpoint
        of this run (fdem.run.checkpoint.read) to continue from, bitwise as if never stopped."""
        path = self.output_folder(out_dir)
        self.status_label = str(out_dir)
        scratch = path if path != Path(out_dir) else None
        folder = output.RunFolder(path)
        (folder.path / "config.toml").write_text(config_text or "")
        try:
            summary = self._run(folder, stages, history_every, field_every, observers, progress, finalize, command, title,
                                checkpoints, resume)
        except FdemError as e:
            folder.fail(str(e))
            raise
        except RuntimeError as e:  # raised by the C++ loop: inverted element, NaN
            folder.fail(str(e))
            raise InstabilityError(str(e)) from None
        finally:
            if scratch is not None:
                import shutil

                shutil.rmtree(scratch, ignore_errors=True)
                self._scratch.pop(str(out_dir), None)
        if scratch is None:
            folder.finish(summary)
        return summary

    @property
    def writes_output(self) -> bool:
        """This process writes the run folder: one process, or rank 0 of an MPI run."""
        return self.partition is None or self.partition.rank == 0

    def output_folder(self, out_dir) -> Path:
        """The folder this process writes a run into: out_dir; on an MPI rank other than 0 a
        scratch folder instead, the same one for the same out_dir (an experiment puts its own
        files beside the run's), removed when run() ends: rank 0 writes the results."""
        if self.writes_output:
            return Path(out_dir)
        if str(out_dir) not in self._scratch:
            import tempfile

            self._scratch[str(out_dir)] = Path(tempfile.mkdtemp(prefix=f"fdem-rank{self.partition.rank}-"))
        return self._scratch[str(out_dir)]

    def _run(self, folder, stages, history_every, field_every, observers, progress, finalize, command, title,
             checkpoints=None, resume=None) -> dict:
        from fdem.run import checkpoint as ckpt

        position = None
        if resume is not None:
            if checkpoints is not None:
                resume.check_config(checkpoints.config_text)
            resume.restore(self)
            self.migrations = int(resume.state.get("migrations", 0))  # the run's, not the restore's own
            if checkpoints is not None:
                checkpoints.set_state(resume.state.get("experiment", {}))
            position = resume.state["position"]
        columns = list(resume.state["columns"]) if resume is not None else list(self.history_row().keys())
        history = output.HistoryWriter(folder.partial("history.csv"), columns)
        for row in (resume.state["rows"] if resume is not None else []):
            history.write(row)
        self.rows = history.rows
        t_end = sum(s.duration if s.duration is not None else (s.length(self.dt) or math.inf) * self.dt for s in stages)
        # the migration first in its round: before any action computes this step's forces
        actions = self.migration_actions() + self.release_actions(before=t_end) + [self.history_action(history_every, history, observers)]
        series = None
        if field_every:
            pvd = folder.partial("fields.pvd")
            frames = [tuple(f) for f in resume.state.get("frames", [])] if resume is not None else None
            series, view = None, None
            some = self.partition is not None and self.partition.numbering is not None
            if not some:
                series = output.FieldSeries(folder.path, "fields", self.model.layout.cell_nodes, self.model.cell_fields(self),
                                            frames=frames)
            else:  # ranks holding some of the particles: the whole mesh on rank 0, which writes the frames
                from fdem.parallel import whole_model

                view = whole_model.of_run(self, self.particles, root=0)
                if view is not None:
                    series = output.FieldSeries(folder.path, "fields", view.cell_nodes,
                                                {"particle": view.particle_of_cell.astype(np.int32)}, frames=frames)
            if frames and series is not None:
                pvd.write_text(series.pvd_text())
            actions.append(self.fields_action(field_every, series, pvd, view))
        t0 = wallclock.perf_counter()
        last_write = [t0]

        wall_before = float(resume.state.get("wall_s", 0.0)) if resume is not None else 0.0

        def state(pos: dict) -> dict:
            return {"position": pos, "columns": columns, "rows": ckpt.jsonable_rows(history.rows),
                    "partition": None if self.partition is None else self.partition.owner.tolist(),
                    "migrations": self.migrations,
                    "wall_s": wall_before + wallclock.perf_counter() - t0,
                    "frames": [list(f) for f in series.frames] if series else [],
                    "experiment": checkpoints.get_state()}

        comm = self.partition.comm if self.partition is not None else None  # MPI ranks: rank 0 writes the file
        lead = comm is None or comm.Get_rank() == 0
        ckpt_path = checkpoints.path if checkpoints is not None else None

        def write(pos: dict, path) -> None:
            if lead:
                checkpoints.keep_earlier()  # the checkpoint it replaces, if the policy keeps some
            ckpt.write(path, self.solver.save(), state(pos), checkpoints.config_text, comm=comm)
            last_write[0] = wallclock.perf_counter()

        def keep_stage_file(name: str) -> None:
            if lead:
                import shutil

                shutil.copyfile(checkpoints.path, checkpoints.stage_file(name))

        last_actions, between = [], None
        if checkpoints is not None:
            def periodic(run):
                if run._end_stage:
                    return  # the stage ends in this round: its checkpoint follows
                due = wallclock.perf_counter() - last_write[0] >= 60.0 * checkpoints.minutes
                if comm is not None:
                    due = comm.bcast(due, root=0)  # rank 0's clock decides for all
                if due:
                    write({"stage": run.stage_index, "started_at": run.stage_started_at, "skip_round": True}, ckpt_path)

            def between(run, k):
                write({"stage": k, "started_at": None, "skip_round": False}, ckpt_path)
                keep_stage_file(stages[k - 1].name)

            last_actions = [Every(history_every, periodic, "checkpoint", at_end=False)]
        try:
            self.execute(stages, actions, progress, resume=position, last_actions=last_actions, between_stages=between)
        finally:
            history.close()
        if checkpoints is not None:  # the end state (a run can be extended from it)
            write({"stage": len(stages), "started_at": None, "skip_round": False}, ckpt_path)
            keep_stage_file(stages[-1].name)
        session = wallclock.perf_counter() - t0
        wall = wall_before + session  # the whole history's, earlier processes (resumed from) included
        command = command or self.name
        n_cells, n_nodes, n_particles = self.whole_counts()
        output.plot_energies(folder.partial("energy.png"), history.rows,
                             title or f"fdem {command}: {n_cells} P{self.model.layout.degree} tets")
        last = history.rows[-1]
        summary = {
            "command": command,
            "n_cells": n_cells,
            "n_nodes": n_nodes,
            "n_particles": n_particles,
            "order": self.model.layout.degree,
            "dt_s": self.dt,
            "dt_stable_s": self.dt_stable,
            **self.step_estimate.summary(),
            "steps": int(self.solver.steps_done),
            "time_s": self.solver.time,
            "wall_s": wall,
            "threads": self.threads,
            "ranks": 1 if self.partition is None else self.partition.size,
            "migrations": self.migrations,
            "W_J": last["W_J"], "Es_J": last["Es_J"], "Ek_J": last["Ek_J"], "Edamp_J": last["Edamp_J"],
            "energy_residual": last["energy_residual"],
            "energy_residual_max": residual_max(history.rows),
            "field_frames": len(series.frames) if series else 0,
            "cost_split_s": self.cost_split(session),
        }
        for t in self.terms:
            summary.update(t.summary(self, history.rows))
        if finalize is not None:
            finalize(self, folder, summary)
        return summary


def intervals(duration: float, out: dict, dt: float) -> tuple[int, int]:
    """History and field periods in steps from the config section ``output`` (0 = duration / 200
    and duration / 10; a negative field interval: no fields)."""
    hist_every = max(1, int(round((out["history_interval"] or duration / 200) / dt)))
    field_int = out["field_interval"] or duration / 10
    field_every = max(1, int(round(field_int / dt))) if field_int > 0 else 0
    return hist_every, field_every
