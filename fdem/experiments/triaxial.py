"""`fdem triaxial`: the drained triaxial compression test of a granular sample (paper Sect. 4.2
and 5.1, Figs. 7-10, 14, 20-21). Doc: docs/triaxial.md.

    cfg = config.load(triaxial.SCHEMA, path, ["triaxial.sample=\\"results/sample\\""])
    summary = TriaxialTest(cfg).run("results/triaxial")

Set-up: the sample's hulls (fdem.samples.sample) meshed at the run's h and order, breakable (a
CIE on every interior facet) or not (cohesive.breakable = "none") from the same packing; rigid
platens at the bottom (fixed) and top of the sample; a membrane cylinder (fdem.physics.membrane)
around it whose end rings are clamped to the platens (they follow the platens' motion), the
confining pressure a follower load on it (fdem.physics.pressure), membrane-particle contact.
The packing's rigid wall is not part of the test.

Protocol (stages of a Run, each ending in a checkpoint):
- consolidate: the pressure rises smoothly to triaxial.pressure over pressure_ramp; the top
  platen is stress controlled (servo) to the axial force p A, A = V/H the sample's current mean
  area; ends when |sigma_a/p - 1| < consolidation_tolerance and E_k/W < consolidation_rest.
  Consolidation is preparation: it is damped (consolidation_damping).
- shear: the top platen moves down at the strain rate of the inertial number (or a given one)
  after a smooth start, the bottom platen fixed, the pressure constant, to shear.max_strain.
  Undamped by default (the paper, Sect. 5.4: "damping coefficient is 0").

Measured in every history row (compression positive): eps_a = (h0 - H)/h0 and eps_v = (V0 -
V)/V0 from the start of shearing (and from the installation: *_consolidation); V the volume
inside the membrane's inner face and the platens (divergence theorem); A = V/H; sigma_1 = top
platen force / A (the platens touch the particles only: no membrane force to remove; the
membrane's axial force on the rings is reported); sigma_3 = p and the radial stress the
membrane contact actually applies; q, p; broken CIEs; energies.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import warnings
import time as wallclock
from pathlib import Path

import numpy as np

from fdem import config
from fdem.config.params import Param, Schema, Section, interval, nonnegative, one_of, positive
from fdem.errors import ConfigError, InstabilityError
from fdem.experiments.crushing import CALIBRATED, WHY_CALIBRATED
from fdem.physics import bulk as bulk_mod
from fdem.physics import contact as contact_mod
from fdem.physics import membrane as membrane_mod
from fdem.physics import platens as platens_mod
from fdem.physics.bulk import MATERIAL
from fdem.physics.cohesive import COHESIVE
from fdem.physics.contact import CONTACT
from fdem.physics.membrane import MEMBRANE
from fdem.physics.platens import PLATEN
from fdem.physics.pressure import PressureLoad
from fdem.physics.term import Term
from fdem.run import checkpoint as ckpt
from fdem.run.driver import DAMPING, RUN, TIME, Run, set_threads
from fdem.run.stages import Every, Stage
from fdem.samples import sample as sample_mod


# Below this enclosed void ratio the membrane has folded through the sample (it encloses less
# than 90 % of the grains' volume): the run stops with an error.
FOLDED_VOID_RATIO = -0.1

# The first stage; its end checkpoint, checkpoint.after-consolidate.h5, is a consolidated sample
# from which other runs shear (--start-from).
CONSOLIDATE = "consolidate"


def _check_specimen(s: dict, cfg: dict) -> None:
    if s["h_relative"] and s["h"] >= 1:
        raise ConfigError(f"specimen.h must be < 1 (a fraction of d_eq) with h_relative, got {s['h']}")


SPECIMEN = Section({
    "h": Param(0.006, "m", "element size of the particles' mesh (a fraction of each d_eq with h_relative)", positive,
               "ours: the demo's 30-minute budget (docs/triaxial.md); the paper: ~4.5 mm, 10-node tets"),
    "order": Param(1, doc="element order (1: 4-node, 2: 10-node tets)", check=one_of(1, 2), source="ours; the paper: 2"),
    "h_relative": Param(False, doc="h is a fraction of each particle's d_eq"),
    "mass_scaling_quantile": Param(0.99, "-", "selective mass scaling: elements whose bound omega_e^2 exceeds this quantile "
                                   "of all elements' get mass added down to it (fdem.physics.bulk.with_mass_scaling; the "
                                   "added fraction is in the summary); 1 = off", interval(0.5, 1.0),
                                   "ours: a quasi-static test; the slivers of the hull meshes would set the step "
                                   "(demo sample, h = 8 mm: dt x 3.3 for 0.18 % added mass, docs/triaxial.md)"),
    "cap_ratio": Param(0.15, "-", "boundary caps (tets with two faces on nearly coplanar hull facets) thinner than this "
                       "fraction of their longest edge are peeled off the hull meshes, each particle losing at most "
                       "0.5 % of its volume (fdem.geometry.boundary_caps); 0 = the hulls exactly", interval(0.0, 0.5),
                       "ours: demo sample, h = 8 mm: the thinnest face that may touch 0.214 -> 0.900 mm, dt x 1.35 "
                       "breakable, x 1.63 unbreakable, 4.2e-4 of the volume (docs/triaxial.md)"),
}, doc="The particles' mesh of the triaxial test (from the sample's hulls).", validate=_check_specimen)


def _check_triaxial(t: dict, cfg: dict) -> None:
    if not t["sample"]:
        raise ConfigError("fdem triaxial needs a sample: --sample DIR (a folder written by `fdem sample`)")


TRIAXIAL = Section({
    "sample": Param("", doc="the sample folder (written by `fdem sample`)"),
    "pressure": Param(0.8e6, "Pa", "confining pressure sigma_3 on the membrane", positive,
                      "paper Sect. 5.1 (Figs. 7-11, 14, 20-21); 0.4-1.6 MPa in Sect. 5.2"),
    "pressure_ramp": Param(1e-3, "s", "the pressure rises smoothly from 0 over this time", positive,
                           "ours: ~25 axial wave transits of the demo sample (docs/triaxial.md)"),
    "consolidation_tolerance": Param(0.01, "-", "consolidated when |sigma_a / p - 1| is below this", interval(0.0, 1.0, False, True),
                                     "ours: the platen stress within 1 % of the pressure"),
    "consolidation_rest": Param(1e-3, "-", "... and E_k / W below this", positive, "ours"),
    "consolidation_max_time": Param(0.02, "s", "bound of the consolidation's simulated time", positive, "ours"),
    "consolidation_damping": Param(1000.0, "1/s", "mass-proportional damping while consolidating (preparation)", nonnegative,
                                   "ours: damps the sample's axial mode (~2 kHz) in a few periods"),
    "servo_time": Param(2e-4, "s", "response time tau of the top platen's stress control: gain = H / (E_servo A tau)", positive,
                        "ours"),
    "servo_modulus": Param(2e8, "Pa", "stiffness estimate E_servo of the sample for the servo gain", positive,
                           "ours: a dense rockfill at ~1 MPa (order of magnitude)"),
    "servo_speed": Param(0.5, "m/s", "speed limit of the servo-controlled platen", positive, "ours"),
    "membrane_gap": Param(1e-4, "m", "clearance between the outermost particle node and the membrane's inner face as installed",
                          nonnegative, "ours"),
    "checkpoint_minutes": Param(5.0, "min", "wall time between checkpoints inside a stage (0: at every history row)",
                                nonnegative, "ours: a killed run loses at most a few minutes"),
    "checkpoints_kept": Param(0, "-", "checkpoints kept beside checkpoint.h5 when a later one replaces them (checkpoint.earlier-1.h5 "
                              "the newest): a run can be taken up again from before an event noticed later", nonnegative,
                              "ours: each is as large as checkpoint.h5 (130 MB for the breakable demo on 2 ranks)"),
}, doc="The triaxial test's set-up and consolidation (fdem.experiments.triaxial).", validate=_check_triaxial)

def _check_shear(sh: dict, cfg: dict) -> None:
    if 0.0 < sh["start_strain"] < sh["ramp_strain"]:
        raise ConfigError(f"shear.start_strain = {sh['start_strain']:g} is shorter than its smooth start "
                          f"(shear.ramp_strain = {sh['ramp_strain']:g}): give 0 or at least ramp_strain")
    if sh["start_strain"] >= sh["max_strain"]:
        raise ConfigError(f"shear.start_strain = {sh['start_strain']:g} (the slow start) must be below shear.max_strain = "
                          f"{sh['max_strain']:g}: give shear.start_strain = 0 for a test without it")


SHEAR = Section({
    "inertial_number": Param(1e-2, "-", "inertial number I = eps_dot d50 sqrt(rho / p) of the shearing (sets the rate)", positive,
                             "derived: the paper's implied I ~ 1e-2 (sources.md, 'The shearing rate'); quasi-static below ~1e-3 (GDR MiDi 2004, [S40])"),
    "strain_rate": Param(0.0, "1/s", "axial strain rate; 0 = from the inertial number", nonnegative),
    "ramp_strain": Param(5e-4, "-", "the platen speed rises smoothly over about this axial strain", nonnegative, "ours"),
    "start_strain": Param(1.5e-3, "-", "axial strain sheared first at start_rate_factor x the rate (a quasi-static start, where "
                          "E_i is measured over eps_a <= 0.1 %); 0 = none", nonnegative,
                          "ours: at I = 1e-2 the start-up wave spans ~0.5 % of strain on the demo sample, at 1e-3 "
                          "~0.025 % (docs/triaxial.md)"),
    "start_rate_factor": Param(0.1, "-", "strain rate of the start over the shearing rate", interval(0.0, 1.0, False, True),
                               "ours"),
    "max_strain": Param(0.16, "-", "shear to this axial strain", interval(0.0, 1.0, True, True), "paper Sect. 4.2: ~16 %"),
    "history_strain": Param(2e-4, "-", "a history row every this much axial strain (also during consolidation, in time)", positive,
                            "ours: 800 rows to 16 %"),
    "field_strain": Param(0.01, "-", "a ParaView frame every this much axial strain; 0 = none", nonnegative, "ours"),
    "damping": Param(0.0, "1/s", "mass-proportional damping while shearing", nonnegative, "paper Sect. 5.4: damping coefficient 0"),
    "snapshot_strains": Param([0.0, 0.04, 0.08, 0.12, 0.16], "-", "axial strains of the deformed-sample pictures (Figs. 7-9)",
                              any_length=True),
}, doc="The shearing stage of the triaxial test (fdem.experiments.triaxial).", validate=_check_shear)

WHY_CONTACT = "fdem triaxial: the particles and platens act through the contact"
SCHEMA = Schema({
    "specimen": SPECIMEN,
    "material": MATERIAL,
    "cohesive": COHESIVE.with_defaults(WHY_CALIBRATED, **CALIBRATED).with_defaults("fdem triaxial: breakable grains", enabled=True),
    "contact": CONTACT.with_defaults(WHY_CONTACT, enabled=True),
    "membrane": MEMBRANE,
    "time": TIME.without("duration"),
    "damping": DAMPING.without("mass"),
    "run": RUN,
    "triaxial": TRIAXIAL,
    "shear": SHEAR,
})
SCHEMAS = {"triaxial": SCHEMA}


def strain_rate(cfg: dict, d50: float) -> float:
    """eps_dot [1/s]: shear.strain_rate, or I / (d50 sqrt(rho / p))."""
    sh = cfg["shear"]
    if sh["strain_rate"] > 0:
        return sh["strain_rate"]
    return sh["inertial_number"] / (d50 * math.sqrt(cfg["material"]["rho"] / cfg["triaxial"]["pressure"]))


def shear_duration(sh: dict, eps_dot: float) -> float:
    """Time from the start of the shearing (section `shear`) at the rate eps_dot [1/s] to
    shear.max_strain [s], with the slow start; an upper bound within one ramp."""
    if sh["start_strain"] <= 0:
        return (sh["max_strain"] + sh["ramp_strain"]) / eps_dot
    slow = sh["start_rate_factor"] * eps_dot
    return (sh["start_strain"] + 1.5 * sh["ramp_strain"]) / slow + (sh["max_strain"] - sh["start_strain"]) / eps_dot


def inertial_number(eps_dot: float, d50: float, rho: float, p: float) -> float:
    return eps_dot * d50 * math.sqrt(rho / max(p, 1e-300))


def enclosed_volume(x: np.ndarray, triangles: np.ndarray, bottom: np.ndarray, top: np.ndarray) -> tuple[float, float]:
    """(V, A_lat): the volume enclosed by the membrane triangles (outward) closed by flat caps on
    its end rings (divergence theorem, V = 1/6 sum x0 . (x1 x x2)), and the membrane's area."""
    a, b, c = x[triangles[:, 0]], x[triangles[:, 1]], x[triangles[:, 2]]
    V = np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0
    A = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()
    for ring, sign in ((top, 1.0), (bottom, -1.0)):  # caps: top normal +z, bottom -z (rings run counterclockwise)
        r = x[ring]
        ctr = r.mean(axis=0)
        r1 = np.roll(r, -1, axis=0)
        V += sign * np.einsum("j,ij->", ctr, np.cross(r, r1)) / 6.0
    return float(V), float(A)


class TriaxialTest:
    """The triaxial test on a sample folder: the model, the stages, the measurements, the
    checkpoints and the results (see the module docstring)."""

    command_name = "triaxial"

    def __init__(self, cfg: dict, log=print, comm=None):
        """comm: an mpi4py communicator of several ranks to split the particles over (fdem.parallel)."""
        self.cfg, self.log = cfg, log
        self.rank = 0 if comm is None else comm.Get_rank()  # the archive this process restores from a checkpoint
        t, m = cfg["triaxial"], cfg["membrane"]
        self.sample = sample_mod.load(t["sample"])
        sp = cfg["specimen"]
        set_threads(cfg["run"]["threads"])  # the set-up's own loops use the run's threads too
        t0 = wallclock.perf_counter()
        share, ids = self._share(comm)  # ranks that each hold their own particles (run.rank_model = "own"), else None
        self.share = share
        particles = self.sample.mesh(sp["h"], sp["order"], sp["h_relative"], cap_ratio=sp["cap_ratio"], ids=ids)
        X0 = np.asarray(particles.mesh.geometry.x, dtype=float)
        r_max, z_min, z_max = float(np.max(np.hypot(X0[:, 0], X0[:, 1]))), float(X0[:, 2].min()), float(X0[:, 2].max())
        if share is not None:  # every particle is meshed by its owner: the whole model's extremes, exactly
            from mpi4py import MPI

            r_max, z_max = comm.allreduce(r_max, op=MPI.MAX), comm.allreduce(z_max, op=MPI.MAX)
            z_min = comm.allreduce(z_min, op=MPI.MIN)
        z_lo, z_hi = min(0.0, z_min), max(self.sample.height, z_max)
        skin = membrane_mod.contact_skin(m)
        self.radius = max(self.sample.radius, r_max) + t["membrane_gap"] + skin  # mid-surface: the inner face clears the grains
        self.skin = skin
        mesh = membrane_mod.mesh_from_config(m, self.radius, z_hi - z_lo, z_lo)
        own = membrane_mod.build_membrane(mesh, m, mesh.X, 0).mass
        coh = cfg["cohesive"]
        self.breakable = coh["enabled"] and coh["breakable"] != "none"
        model, cohesive = bulk_mod.build_breakable_model(particles, sp["order"], cfg["material"], coh, seed=cfg["run"]["seed"],
                                                         bulk_viscosity=cfg["damping"]["bulk_viscosity"], extra_nodes=(mesh.X, own),
                                                         gather=share)
        model, self.added_mass = bulk_mod.with_mass_scaling_above(model, sp["mass_scaling_quantile"])
        n_part = int(model.layout.n_nodes - mesh.n_nodes)
        X = model.layout.X
        membrane = membrane_mod.build_membrane(mesh, m, X, n_part)
        platens = {"bottom": {**PLATEN.defaults(), "at": "point", "point": [0.0, 0.0, z_lo], "normal": [0.0, 0.0, 1.0]},
                   "top": {**PLATEN.defaults(), "at": "point", "point": [0.0, 0.0, z_hi], "normal": [0.0, 0.0, -1.0]}}
        contact = contact_mod.build_contact(model, particles, cfg["contact"], platens, cohesive, phi_f_deg=coh["phi_f_deg"])
        self.surface0 = membrane_mod.particle_surface_triangles(model, particles)
        mcontact = membrane_mod.build_membrane_contact(membrane, self.surface0, X, m)
        # p acts on the membrane's inner face (the sample's surface), not its larger mid-surface: a
        # membrane that wrinkles rather than carry hoop compression would pass p (R_mid / R_inner) on.
        # The clamped rings take their vertices' shares (a conservative load: docs/triaxial.md,
        # "Membrane ends"); the thin end rows keep that small.
        apothem = self.radius * math.cos(math.pi / mesh.n_theta)
        pressure = PressureLoad(membrane.triangles, X, t["pressure"], ramp=t["pressure_ramp"], t_start=0.0, name="confining",
                                area_factor=(apothem - skin) / apothem)
        self.columns = _Columns(self)
        self.engine = Run(model, [cohesive, contact, contact.platens, membrane, mcontact, pressure, self.columns],
                          time=cfg["time"], damping={"mass": t["consolidation_damping"]}, threads=cfg["run"]["threads"],
                          name="triaxial", comm=comm,
                          # a kept split: no migration searches with own models, on any rank count (one process too)
                          migrate_every=0 if cfg["run"]["rank_model"] == "own" else cfg["run"]["migrate_every"])
        self.model, self.particles, self.cohesive = model, particles, cohesive
        held = (int(particles.n_particles), int(model.n_cells))
        self.held = [held] if comm is None else comm.allgather(held)  # what each rank's model holds (particles, cells)
        self.contact, self.platens, self.membrane, self.mcontact, self.pressure = contact, contact.platens, membrane, mcontact, pressure
        self.solver = self.engine.solver
        self.n_part = n_part
        self.rings = np.concatenate([membrane.bottom, membrane.top]).astype(np.int64)
        self.ring_dofs = (3 * self.rings[:, None] + np.arange(3)).ravel()
        self.solver.set_prescribed(self.ring_dofs, np.zeros(len(self.ring_dofs)))
        self.area0 = math.pi * self.sample.radius ** 2
        self.d50 = self.sample.d50
        self.confinement = membrane_mod.confinement_number(m, t["pressure"], self.d50)
        if self.confinement > membrane_mod.CONFINEMENT_NUMBER_LIMIT:
            warnings.warn(f"triaxial: membrane confinement number p d50 / (mu0 t0) = {self.confinement:.1f} > "
                          f"{membrane_mod.CONFINEMENT_NUMBER_LIMIT:g}: a membrane this thin has folded through coarse samples "
                          f"(docs/triaxial.md, \"Membrane thickness\"); membrane.thickness >= "
                          f"{membrane_mod.thickness_for_confinement(m, t['pressure'], self.d50):.2e} m keeps it at the limit",
                          stacklevel=2)
        self.eps_dot = strain_rate(cfg, self.d50)
        dt = self.engine.dt
        self.history_every = max(1, int(round(cfg["shear"]["history_strain"] / self.eps_dot / dt)))
        fs = cfg["shear"]["field_strain"]
        self.field_every = max(1, int(round(fs / self.eps_dot / dt))) if fs > 0 else 0
        self.setup_wall_s = wallclock.perf_counter() - t0
        # experiment state (checkpointed)
        self.state = {"stage": 0, "h_install": z_hi - z_lo, "V_install": None, "h0": None, "V0": None, "shear_start_t": None,
                      "velocity": None, "ramp": None, "phases": None, "n_broken_surface": 0, "consolidated": None, "snapshots": [],
                      "ring_z": None}
        self.out_dir: Path | None = None

    def _share(self, comm):
        """(ParticleShare, ids) when every rank holds only its own particles (run.rank_model =
        "own": the split of the sample, kept; the contact takes the others' elements as ghost
        copies, docs/parallel.md); (None, None): every rank the whole model."""
        if comm is None or comm.Get_size() < 2 or self.cfg["run"]["rank_model"] != "own":
            return None, None
        from fdem.parallel.blocks import ParticleShare
        from fdem.parallel.local_model import split_sample

        sp = self.cfg["specimen"]
        owner = split_sample(self.sample, comm.Get_size(), sp["h"], sp["h_relative"])
        return ParticleShare(owner, comm), np.flatnonzero(owner == self.rank)

    # --- the shearing rate ----------------------------------------------------------------------
    def shear_phases(self) -> list[tuple[float, float, float]]:
        """The top platen's speed while shearing, as platens.phased_path phases (ramp, speed,
        hold): with shear.start_strain, a start at start_rate_factor x the rate up to that strain,
        then a smooth rise to the rate; else the smooth rise alone."""
        sh, h0, r = self.cfg["shear"], self.state["h0"], self.eps_dot
        if sh["start_strain"] <= 0:
            return [(sh["ramp_strain"] / r, r * h0, math.inf)]
        rs = sh["start_rate_factor"] * r
        # the first ramp covers half its strain at the start rate: hold until start_strain; the
        # rise to the rate takes as long as the first ramp (a jump to it would start a wave at the
        # strains of E_50, as the start at once does at those of E_i)
        ramp = sh["ramp_strain"] / rs
        return [(ramp, rs * h0, (sh["start_strain"] - 0.5 * sh["ramp_strain"]) / rs), (ramp, r * h0, math.inf)]

    def shear_rate(self, t: float) -> float:
        """The axial strain rate [1/s] of the top platen at time t while shearing (over h0)."""
        tau = t - self.state["shear_start_t"]
        return platens_mod.phased_speed([tuple(p) for p in self.state["phases"]], tau) / self.state["h0"] if tau > 0 else 0.0

    def shear_duration(self) -> float:
        """Time from the start of shearing to shear.max_strain [s] (an upper bound within one ramp)."""
        return shear_duration(self.cfg["shear"], self.eps_dot)

    # --- geometry and measurements ------------------------------------------------------------
    def platen_z(self, name: str) -> float:
        return float(self.platens.state(name)["point"][2])

    def height(self) -> float:
        return self.platen_z("top") - self.platen_z("bottom")

    def volume(self) -> tuple[float, float]:
        """(V inside the membrane's inner face and the platens [m^3], the membrane's area [m^2])."""
        x = np.asarray(self.solver.x)
        V, A_lat = enclosed_volume(x, self.membrane.triangles, self.membrane.bottom, self.membrane.top)
        return V - self.skin * A_lat, A_lat

    def measure(self, e: dict) -> dict:
        st = self.state
        H = self.height()
        V, A_lat = self.volume()
        A = V / H
        F_top = float(self.platens.state("top")["normal_force"])
        F_bot = float(self.platens.state("bottom")["normal_force"])
        p_cell = float(self.pressure.kernel.current_pressure)
        s1 = F_top / A
        x = np.asarray(self.solver.x)
        f = np.asarray(self.mcontact.kernel.node_forces())[self.n_part:]  # contact force on the membrane nodes
        xm = x[self.n_part:]
        # the push of the grains on the membrane = the membrane's on the grains, as a mean stress on
        # the inner face: sum f . x_horizontal = 2 sigma_r V for a uniform lateral stress on a prism
        # (exact for the polygonal membrane, where radial projections at the nodes are not), with V
        # the volume inside the mid-surface, on which the node forces act, over the area factor
        moment = float(np.sum(f[:, 0] * xm[:, 0] + f[:, 1] * xm[:, 1]))
        sigma_r = moment / max(2.0 * (V + self.skin * A_lat) * self.pressure.area_factor, 1e-300)
        ring_top = self.membrane.ring_force("top")
        ring_bot = self.membrane.ring_force("bottom")
        h_i, V_i = st["h_install"], st["V_install"] if st["V_install"] is not None else V
        shear = st["h0"] is not None
        eps_a = (st["h0"] - H) / st["h0"] if shear else 0.0
        eps_v = (st["V0"] - V) / st["V0"] if shear else 0.0
        q = s1 - p_cell
        p_mean = (s1 + 2 * p_cell) / 3
        eps_dot = self.shear_rate(self.solver.time) if shear else 0.0
        return {"stage": st["stage"], "eps_a": eps_a, "eps_v": eps_v, "eps_a_consolidation": (h_i - H) / h_i,
                "eps_v_consolidation": (V_i - V) / V_i, "height_m": H, "volume_m3": V, "area_m2": A,
                "void_ratio": (V - self.sample.solid_volume) / self.sample.solid_volume,
                "sigma_1_Pa": s1, "sigma_1_bottom_Pa": F_bot / A, "sigma_3_Pa": p_cell, "sigma_r_membrane_Pa": sigma_r,
                "q_Pa": q, "p_Pa": p_mean, "top_force_N": F_top, "bottom_force_N": F_bot,
                "membrane_axial_force_top_N": float(ring_top[2]), "membrane_axial_force_bottom_N": float(ring_bot[2]),
                "inertial_number": inertial_number(eps_dot, self.d50, self.cfg["material"]["rho"], p_mean),
                "Ek_over_W": e["Ek"] / max(abs(e["W"]), 1e-300)}

    # --- the protocol -----------------------------------------------------------------------------
    def follow_platens(self, run) -> None:
        """The membrane's end rings follow their platens (O-ring clamps): each ring's z velocity
        until the next check is the platen's mean velocity over the last interval plus the
        catch-up of the ring's lag over one interval."""
        T = self.history_every * run.dt
        x = np.asarray(run.solver.x)
        zr = {k: float(x[getattr(self.membrane, k)[0], 2]) for k in ("bottom", "top")}
        zp = {k: self.platen_z(k) for k in ("bottom", "top")}
        prev = self.state["ring_z"] or zp
        vel = np.zeros((len(self.rings), 3))
        nb = len(self.membrane.bottom)
        for k, sl in (("bottom", slice(0, nb)), ("top", slice(nb, None))):
            vel[sl, 2] = (zp[k] - prev[k]) / T + (zp[k] - zr[k]) / T
        self.state["ring_z"] = zp
        run.solver.set_prescribed(self.ring_dofs, vel.ravel())

    def update_surface(self) -> None:
        """The particle surface of the membrane contact: exterior faces and fracture faces (on MPI
        ranks, of this rank's particles: the run's own cohesive term). Renewed on every rank when
        the whole model's broken count changes: the same steps as one process, and a count that
        is the same on every rank (the checkpoint keeps rank 0's experiment state)."""
        coh = self.engine.cohesive
        n = int(self.engine.sum(int(coh.elements.n_broken) if coh is not None and coh.n_cie else 0))
        if n != self.state["n_broken_surface"]:
            tri = np.concatenate([self.surface0, membrane_mod.fracture_triangles(self.model, coh)])
            self.mcontact.set_particle_surface(tri)
            self.state["n_broken_surface"] = n

    def servo_gain(self) -> float:
        t = self.cfg["triaxial"]
        return self.height() / (t["servo_modulus"] * self.area0 * t["servo_time"])

    def stages(self) -> list[Stage]:
        t, sh = self.cfg["triaxial"], self.cfg["shear"]
        dt = self.engine.dt
        every = self.history_every

        def consolidate_enter(run):
            self.state["stage"] = 0
            self.state["V_install"] = self.volume()[0]
            self.platens.hold("bottom", run.solver.time)
            self.platens.servo("top", 0.0, self.servo_gain(), t["servo_speed"])

        def folded(run):
            # the membrane has no bending stiffness and no self-contact: pressed into voids wider
            # than itself it can fold through the sample, and the volume it encloses falls below
            # the grains' own (by far more than their elastic compression, ~1e-4 here): the test
            # means nothing after that, so it stops and says so
            if run.rows and run.rows[-1]["void_ratio"] < FOLDED_VOID_RATIO:
                r = run.rows[-1]
                raise InstabilityError(f"triaxial: the membrane folded into the sample at eps_a = {r['eps_a']:.4f} (t = "
                                       f"{r['time_s']:.4e} s): it encloses less than the grains' volume (void ratio "
                                       f"{r['void_ratio']:.3f}, membrane stretch up to {r['membrane_stretch_max']:.2f}); the "
                                       f"sample is too coarse for the membrane (D / d_max small: docs/triaxial.md)")

        def consolidate_check(run):
            folded(run)
            self.follow_platens(run)
            self.update_surface()
            p = float(self.pressure.kernel.current_pressure)
            V, _ = self.volume()
            area = V / self.height()
            self.platens.servo("top", p * area, self.servo_gain(), t["servo_speed"])
            if run.solver.time < t["pressure_ramp"] or not run.rows:
                return
            row = run.rows[-1]
            if abs(row["sigma_1_Pa"] / t["pressure"] - 1) < t["consolidation_tolerance"] and row["Ek_over_W"] < t["consolidation_rest"]:
                run.end_stage("consolidated")

        def consolidate_exit(run):
            r = run.rows[-1]
            self.state["consolidated"] = {"time_s": run.solver.time, "sigma_1_Pa": r["sigma_1_Pa"], "Ek_over_W": r["Ek_over_W"],
                                          "eps_v_consolidation": r["eps_v_consolidation"], "void_ratio": r["void_ratio"],
                                          "reason": run.stop_reason or "time bound"}
            run.stop_reason = ""

        def shear_enter(run):
            self.state["stage"] = 1
            run.solver.mass_damping = sh["damping"]
            self.state["h0"] = self.height()
            self.state["V0"] = self.volume()[0]
            v = self.eps_dot * self.state["h0"]
            ramp = sh["ramp_strain"] / self.eps_dot
            phases = self.shear_phases()
            self.state.update({"velocity": v, "ramp": ramp, "shear_start_t": run.solver.time, "phases": [list(p) for p in phases]})
            self.platens.move_phased("top", run.solver.time, [0.0, 0.0, -1.0], phases)

        def shear_check(run):
            folded(run)
            self.follow_platens(run)
            self.update_surface()
            if run.rows and run.rows[-1]["stage"] == 1:
                self.take_snapshots(run)
                if run.rows[-1]["eps_a"] >= sh["max_strain"]:
                    run.end_stage("maximum axial strain")

        max_consol = int(math.ceil(t["consolidation_max_time"] / dt))
        T_shear = self.shear_duration()
        return [Stage(CONSOLIDATE, max_steps=max_consol, enter=consolidate_enter, exit=consolidate_exit,
                      actions=[Every(every, consolidate_check, "consolidate")]),
                Stage("shear", max_steps=int(math.ceil(1.5 * T_shear / dt)) + every, enter=shear_enter,
                      actions=[Every(every, shear_check, "shear")])]

    # --- snapshots for the figures (Figs. 7-9) ------------------------------------------------
    def take_snapshots(self, run) -> None:
        eps = run.rows[-1]["eps_a"]
        taken = {s["target"] for s in self.state["snapshots"]}
        for target in self.cfg["shear"]["snapshot_strains"]:
            if target not in taken and eps >= target - 0.5 * self.cfg["shear"]["history_strain"]:
                name = f"snapshot_{len(self.state['snapshots']):02d}.npz"
                x, broken = run.positions(root=0), run.broken_cie()  # the whole model (collective on MPI ranks)
                if self.rank == 0:  # the run folder's (the other ranks' scratch folders do not survive a resume)
                    np.savez_compressed(self.out_dir / "snapshots" / name, x=x, broken=broken)
                self.state["snapshots"].append({"target": target, "eps_a": eps, "file": name, "q_Pa": run.rows[-1]["q_Pa"]})

    # --- running -----------------------------------------------------------------------------------
    def describe(self) -> str:
        return f"{self.engine.describe()}, membrane confinement p d50 / (mu0 t0) = {self.confinement:.2f}"

    def checkpoint_policy(self, out_dir: Path, config_text: str) -> ckpt.Policy:
        def get_state():
            return copy.deepcopy(self.state)

        def set_state(s):
            self.state = copy.deepcopy(s)

        return ckpt.Policy(path=out_dir / "checkpoint.h5", minutes=self.cfg["triaxial"]["checkpoint_minutes"],
                           keep=int(self.cfg["triaxial"]["checkpoints_kept"]),
                           config_text=config_text, get_state=get_state, set_state=set_state)

    def run(self, out_dir, progress: bool | None = None, resume: bool = False, observers=(), start_from=None) -> dict:
        """Runs the test into out_dir. resume: continue out_dir's own checkpoint. start_from: a
        consolidated sample of another run (its checkpoint.after-consolidate.h5, or its folder):
        this run shears it with its own [shear] section, all else must be the same."""
        out_dir = Path(out_dir)
        text = resume_text(self.cfg)
        ck = None
        if resume and start_from is not None:
            raise ConfigError("fdem triaxial: --resume continues this run's own checkpoint and --start-from shears "
                              "another run's consolidated sample: give one of them")
        if resume:
            ck = ckpt.read(out_dir / "checkpoint.h5", rank=self.rank)
            ck.check_config(text)
        elif start_from is not None:
            ck = self.consolidated_start(start_from, text)
        self.out_dir = self.engine.output_folder(out_dir)  # on MPI ranks other than 0: the run's scratch folder
        (self.out_dir / "snapshots").mkdir(parents=True, exist_ok=True)
        policy = self.checkpoint_policy(self.out_dir, text)
        from fdem.experiments import triaxial_figures

        return self.engine.run(out_dir, self.stages(), self.history_every, self.field_every, observers=list(observers),
                               progress=progress, config_text=config.dumps(self.cfg),
                               finalize=lambda r, f, s: triaxial_figures.finalize(self, r, f, s), command="triaxial",
                               title=f"fdem triaxial: {self.sample_label()}", checkpoints=policy, resume=ck)

    def consolidated_start(self, start_from, text: str) -> ckpt.Checkpoint:
        """The checkpoint of a consolidated sample, checked to be one of this run's configuration
        but for the shear section, then taken as this run's own (its later checkpoints carry this
        run's configuration). The consolidation's rows come with it."""
        path = Path(start_from)
        if path.is_dir():
            path = path / f"checkpoint.after-{CONSOLIDATE}.h5"
        ck = ckpt.read(path, rank=self.rank)
        pos = ck.state.get("position", {})
        if pos.get("stage") != 1 or pos.get("started_at") is not None:
            raise ConfigError(f"{path}: not a consolidated sample (the checkpoint a run writes when its consolidation ends, "
                              f"checkpoint.after-{CONSOLIDATE}.h5)")
        # a parameter added to the code since, at its default, is the same setting
        diff = config.differing_keys(ck.config_text, text, ignore={("shear",)}, defaults=SCHEMA.defaults())
        if diff:
            raise ConfigError(f"{path}: consolidated with other settings ({', '.join(diff[:6])}); a run that starts "
                              "from it may change only the [shear] section")
        state = copy.deepcopy(ck.state)  # the experiment state goes on in this run's checkpoints: so does where it began
        state.setdefault("experiment", {})["started_from"] = {"checkpoint": str(path.resolve()),
                                                              "config_sha256": ckpt.config_digest(ck.config_text)}
        return dataclasses.replace(ck, config_text=text, state=state)

    def sample_label(self) -> str:
        n_cells = self.model.numbering.whole.total("cells") if self.share is not None else self.model.n_cells  # the whole model's
        return (f"{len(self.sample)} particles, {n_cells} P{self.model.layout.degree} tets, "
                f"{'breakable' if self.breakable else 'unbreakable'}, p = {self.cfg['triaxial']['pressure'] / 1e6:g} MPa")


def resume_text(cfg: dict) -> str:
    """The configuration a resumed run must match: all of it but the thread count (same result
    whatever the thread count) and the checkpoint interval."""
    c = copy.deepcopy(cfg)
    c["run"].pop("threads", None)
    c["triaxial"].pop("checkpoint_minutes", None)
    c["triaxial"].pop("checkpoints_kept", None)
    return config.dumps(c)


class _Columns(Term):
    """The triaxial test's own history columns (a Python-only term of the run)."""
    name = "triaxial"

    def __init__(self, test: TriaxialTest):
        self.test = test

    def columns(self, run, e):
        return self.test.measure(e)

    def distribute(self, partition):
        """Its columns come from what every rank has alike (the membrane, the platens) or what the
        other terms sum over the ranks."""
        return self

    def summary(self, run, rows):
        return {"mass_scaling_quantile": self.test.cfg["specimen"]["mass_scaling_quantile"],
                "added_mass_fraction": self.test.added_mass, "membrane_confinement_number": self.test.confinement,
                "started_from": self.test.state.get("started_from"),  # consolidated_start
                "rank_model": "own" if self.test.share is not None else "whole",
                "particles_held_per_rank": [h[0] for h in self.test.held], "cells_held_per_rank": [h[1] for h in self.test.held]}


def add_parser(sub, common) -> None:
    p = sub.add_parser("triaxial", help="drained triaxial test of a sample (paper Sect. 4.2, 5.1; Figs. 7-10, 14, 20-21)")
    common(p, "results/triaxial")
    p.add_argument("--sample", default=None, help="the sample folder (triaxial.sample), written by `fdem sample`")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    p.add_argument("--start-from", default=None, metavar="RUN",
                   help="shear the consolidated sample of another run (its folder or its checkpoint.after-consolidate.h5) "
                        "with this run's [shear] settings; everything else must be the same")
    p.set_defaults(func=_command, mpi=True)  # the particles split over the ranks


def _command(args) -> int:
    from mpi4py import MPI

    from fdem.cli import report_energies
    from fdem.parallel.partition import abort_on_error

    sets = list(args.set) + ([f"triaxial.sample={str(args.sample)!r}".replace("'", '"')] if args.sample else [])
    cfg = config.load(SCHEMA, args.config, sets, args.seed)
    comm = MPI.COMM_WORLD  # under mpirun -n N: the particles split over the N ranks (fdem.parallel)
    talk = comm.Get_rank() == 0
    with abort_on_error(comm):
        test = TriaxialTest(cfg, comm=comm)
        if talk:
            ranks = f", {comm.Get_size()} MPI ranks" if comm.Get_size() > 1 else ""
            if test.share is not None:  # the line above describes rank 0's model
                ranks += (f" (rank 0's model; each rank holds its own particles, "
                          f"{', '.join(str(h[0]) for h in test.held)} of {len(test.sample)}, and the others' contact "
                          f"elements near them as ghost copies)")
            print(f"fdem triaxial: {test.describe()}{ranks}")
            print(f"triaxial: {test.sample_label()}; shearing at {test.eps_dot:.3g} 1/s (I = "
                  f"{inertial_number(test.eps_dot, test.d50, cfg['material']['rho'], cfg['triaxial']['pressure']):.2g}) to "
                  f"{100 * cfg['shear']['max_strain']:g} %, a history row every {test.history_every} steps")
        s = test.run(args.out, progress=False if args.no_progress or not talk else None, resume=args.resume,
                     start_from=args.start_from)
    if not talk:
        return 0
    print(report_energies(s))
    print(f"triaxial: consolidated at e = {s['void_ratio_consolidated']:.4f}; q_peak {s['q_peak_Pa'] / 1e6:.3f} MPa at eps_a "
          f"{100 * s['eps_a_peak']:.2f} %, phi_p {s['phi_p_deg']:.1f} deg, eps_v at the end {100 * s['eps_v_end']:.2f} %, "
          f"{s.get('broken_cie', 0)} CIEs broken ({100 * s.get('broken_fraction', 0):.2f} %)")
    print(f"output: {args.out}/ (summary.json, history.csv, stress_strain.png, breakage.png, energy_increments.png, "
          f"deformation.png, cut_plane.png, checkpoint.h5, fields.pvd, config.toml)")
    return 0
