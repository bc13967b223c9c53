"""`fdem sample`: a granular sample (paper Sect. 4.1, Figs. 5-6): random convex polyhedra on a
truncated Rosin-Rammler curve, placed without overlap in a tall cylinder, deposited under
gravity and compacted by a top platen inside a rigid frictionless cylinder wall to a target
void ratio, then left to rest; the packing is stored as geometry (hulls + rigid placements,
fdem.samples.sample), meshed for any later run. Doc: docs/sample.md.

Packing is preparation, not measurement (paper: "inter-particle friction is 0 and breakage is
off" during it): the packing mesh is coarse and unbreakable, the particles softer, gravity
stronger and the motion damped, so that it takes thousands rather than millions of steps. Only
the final geometry counts: each particle's placement is the best-fit rigid motion of its nodes.

Protocol (stages of a Run): settle (gravity, until the kinetic energy has decayed); compact
(the top platen comes down at constant speed until the void ratio reaches its target, or the
platen stress reaches packing.compaction_stress: then the void ratio reached is reported); rest
(gravity off, the platen held: an unjammed frictionless packing rearranges until its contacts
carry almost nothing); unload, only if it is still jammed (the top platen under stress control
at a small stress until quiet). Selective mass scaling on the few sliver elements of the coarse
hull meshes keeps them from setting the step.
"""

from __future__ import annotations

import math
import time as wallclock

import numpy as np

from fdem import config
from fdem.config.params import Param, Schema, Section, at_least, interval, nonnegative, one_of, positive
from fdem.errors import ConfigError
from fdem.geometry import polyhedra, psd, rigid
from fdem.physics import bulk as bulk_mod
from fdem.physics import contact as contact_mod
from fdem.physics.bulk import MATERIAL
from fdem.physics.platens import PLATEN
from fdem.physics.pressure import exterior_triangles
from fdem.physics.term import Term
from fdem.physics.wall import CylinderWall
from fdem.run.driver import RUN, Run, refuse_own_models
from fdem.run.stages import Every, Stage
from fdem.samples import separation
from fdem.samples.placement import place_in_cylinder
from fdem.samples.sample import Sample, void_ratio

# The presets: container diameter [m] (H = height_ratio x D) and target void ratio; the particle
# counts follow from the size distribution (tiny ~25, demo ~190, study ~500, paper ~10,000). A
# container only 1.5 d_max wide packs looser at its wall: tiny's target is reachable there.
PRESETS = {"tiny": {"diameter": 0.040, "void_ratio": 0.95}, "demo": {"diameter": 0.080, "void_ratio": 0.5625},
           "study": {"diameter": 0.110, "void_ratio": 0.5625}, "paper": {"diameter": 0.300, "void_ratio": 0.5625}}


# The densest packing of equal spheres has a solid fraction of 0.7405 (Kepler; Hales 2005) and
# random packings of convex grains stay below it (ellipsoids ~0.735, Donev et al. 2004): a
# smaller target void ratio cannot be reached by packing random hulls.
VOID_RATIO_MIN = 1 / 0.7405 - 1


def _check_sample(s: dict, cfg: dict) -> None:
    e = target_void_ratio(s)
    if e < VOID_RATIO_MIN:
        raise ConfigError(f"sample.void_ratio {e} cannot be reached: random packings of convex grains stay above e = "
                          f"{VOID_RATIO_MIN:.3f} (solid fraction 0.74, the densest packing of spheres)")
    if not s["d_min"] < s["d_max"]:
        raise ConfigError(f"sample.d_min ({s['d_min']}) must be smaller than sample.d_max ({s['d_max']})")
    if not s["d_min"] < s["d50"] < s["d_max"]:
        raise ConfigError(f"sample.d50 ({s['d50']}) must lie between sample.d_min and sample.d_max")
    D = container_diameter(s)
    if not D > s["d_max"]:
        raise ConfigError(f"sample: the container (diameter {D} m) must be wider than the largest particle (sample.d_max = {s['d_max']} m)")
    if s["mesh_h"] > 0 and not s["h_relative"] and s["mesh_h"] >= s["d_min"]:
        raise ConfigError(f"sample.mesh_h ({s['mesh_h']} m) must be smaller than the smallest particle (sample.d_min = {s['d_min']} m)")
    if s["mesh_h"] > 0 and s["h_relative"] and s["mesh_h"] >= 1:
        raise ConfigError(f"sample.mesh_h must be < 1 (a fraction of d_eq) with h_relative, got {s['mesh_h']}")


SAMPLE = Section({
    "preset": Param("demo", doc="container size preset: tiny (tests), demo, study, paper (the paper's 300 x 600 mm)",
                    check=one_of(*PRESETS)),
    "diameter": Param(0.0, "m", "container (sample) diameter D; 0 = the preset's", nonnegative),
    "height_ratio": Param(2.0, "-", "sample height H / D", positive, "paper Sect. 4.2: 600 / 300 mm"),
    "void_ratio": Param(0.0, "-", "target void ratio e = (V - V_s)/V_s of the compacted sample; 0 = the preset's",
                        interval(0.0, 10.0, False, False), "paper Sect. 4.1: 0.5625 (demo, study, paper)"),
    "d_min": Param(psd.D_MIN, "m", "smallest equivalent diameter", positive, "paper Sect. 4.1"),
    "d50": Param(psd.D50, "m", "median equivalent diameter by mass", positive, "paper Sect. 4.1"),
    "d_max": Param(psd.D_MAX, "m", "largest equivalent diameter", positive, "paper Sect. 4.1"),
    "uniformity": Param(psd.N_UNIFORMITY, "-", "Rosin-Rammler uniformity n (by mass)", positive,
                        "ours: reproduces the paper's 10,063 particles (10,081 expected; docs/sample.md)"),
    "n_vertices": Param(polyhedra.N_VERTICES, "-", "hull vertices per particle (points on an ellipsoid)", at_least(4),
                        "ours: ~350 P2 tets per particle at h = 4.5 mm, the paper's count (docs/sample.md)"),
    "axis_ratio_min": Param(0.6, "-", "smallest ellipsoid axis ratio b/a, c/a (uniform in [this, 1])", interval(0.05, 1.0),
                            "ours (Ma et al. 2014's generator is not available)"),
    "min_angle_deg": Param(0.0, "deg", "minimum angle between the hull's point directions; 0 = 0.6 x the hexagonal spacing",
                           nonnegative, "ours (no tiny edges)"),
    "gap": Param(1e-3, "m", "clearance of the random placement", positive, "ours"),
    "mesh_h": Param(0.0045, "m", "element size of sample.msh (a fraction of d_eq with h_relative); 0 = no sample.msh",
                    nonnegative, "paper Sect. 4.1: ~4 mm, ~350 tets per particle"),
    "mesh_order": Param(2, doc="element order of sample.msh", check=one_of(1, 2), source="paper: 10-node tets"),
    "h_relative": Param(False, doc="mesh_h is a fraction of each particle's d_eq"),
}, doc="The granular sample (fdem.experiments.sample): particles, sizes, container.", validate=_check_sample)

PACKING = Section({
    "h_relative": Param(1.0, "-", "element size of the coarse packing mesh / d_eq (4-node tets, unbreakable)", interval(0.05, 2.0),
                        "ours: ~20 tets per hull, its facets exactly; 4x fewer tets and a 2.4x larger step than 0.6 (tiny)"),
    "E": Param(1e7, "Pa", "Young's modulus of the particles while packing (softer: larger steps)", positive,
               "ours: the contact overlap at the compaction stress stays < 1e-3 of the element size"),
    "nu": Param(0.2, "-", "Poisson's ratio while packing", interval(-1.0, 0.5, True, True)),
    "penalty_ratio": Param(2.0, "-", "contact penalty eps_p / E while packing (the wall's and platens' follow)", positive,
                           "ours: a larger step; the overlap at the compaction stress stays ~1e-3 of h"),
    "rho": Param(2700.0, "kg/m^3", "density while packing", positive, "the grains' (material.rho)"),
    "gravity": Param(400.0, "m/s^2", "gravity while packing (downward)", positive,
                     "ours: ~40 g, a short fall at a moderate impact speed (the contact overlaps grow with the impact)"),
    "damping": Param(100.0, "1/s", "mass-proportional damping while packing", nonnegative, "ours: terminal speed g/c ~ 4 m/s"),
    "friction": Param(0.0, "-", "inter-particle friction while packing", nonnegative, "paper Sect. 4.1: 0"),
    "platen_speed": Param(1.0, "m/s", "speed of the top platen while compacting (it stops at the target height)", positive, "ours"),
    "compaction_stress": Param(5e4, "Pa", "stop compacting at this platen stress if the void ratio is not reached", positive,
                               "ours: a small container packs looser at its wall"),
    "rest_speed": Param(2e-3, "m/s", "at rest: the rms node speed sqrt(2 E_k / M) below this", positive, "ours"),
    "rest_stress": Param(200.0, "Pa", "a rested packing carrying more than twice this on the top platen or the wall is "
                         "jammed: it is unloaded, the top platen under stress control at this stress until quiet",
                         positive, "ours"),
    "unload_gain": Param(1e-4, "m/(s Pa)", "stress-control gain of the top platen while unloading: v = gain x stress error",
                         positive, "ours"),
    "unload_speed": Param(0.05, "m/s", "speed limit of the top platen while unloading", positive, "ours"),
    "settle_speed": Param(0.2, "m/s", "settling ends when the rms node speed sqrt(2 E_k / M) is below this", positive,
                          "ours: the compaction that follows rearranges the grains anyway"),
    "mass_scaling_quantile": Param(0.95, "-", "selective mass scaling: elements whose bound omega_e^2 exceeds this quantile "
                                   "of all elements' get mass added down to it (fdem.physics.bulk.with_mass_scaling); 1 = off",
                                   interval(0.5, 1.0), "ours: the coarse hull meshes' slivers no longer set the step"),
    "clearance": Param(1e-6, "m", "after packing, particles that overlap (or come closer than this to each other, the wall "
                       "or the platens) are shrunk about their centroids until they do not (fdem.samples.separation)",
                       nonnegative, "ours: the soft packing contact leaves overlaps that the real stiffness would not"),
    "max_time": Param(2.0, "s", "bound of each stage's simulated time", positive, "ours"),
    "check_interval": Param(2e-4, "s", "time between the stage-end checks and history rows", positive, "ours"),
}, doc="The packing run (fdem.experiments.sample): soft, coarse, frictionless, damped.")

SCHEMA = Schema({"sample": SAMPLE, "packing": PACKING, "material": MATERIAL, "run": RUN})
SCHEMAS = {"sample": SCHEMA}


def container_diameter(s: dict) -> float:
    return s["diameter"] if s["diameter"] > 0 else PRESETS[s["preset"]]["diameter"]


def target_void_ratio(s: dict) -> float:
    return s["void_ratio"] if s["void_ratio"] > 0 else PRESETS[s["preset"]]["void_ratio"]


def size_distribution(s: dict) -> psd.RosinRammler:
    return psd.RosinRammler(s["d_min"], s["d_max"], s["d50"], s["uniformity"])


def target_solid_volume(s: dict) -> float:
    D = container_diameter(s)
    return math.pi * (D / 2) ** 2 * s["height_ratio"] * D / (1 + target_void_ratio(s))


def generate(s: dict, seed: int, log=print):
    """Drawn sizes (by mass), hulls and their random loose placement in the cylinder."""
    rng = np.random.default_rng(seed)
    dist = size_distribution(s)
    d = dist.draw_by_mass(target_solid_volume(s), rng)
    kw = {"n_vertices": s["n_vertices"], "axis_ratios": (s["axis_ratio_min"], 1.0)}
    if s["min_angle_deg"] > 0:
        kw["min_angle"] = math.radians(s["min_angle_deg"])
    hulls = polyhedra.random_hulls(d, rng, **kw)
    t0 = wallclock.perf_counter()
    packing = place_in_cylinder(hulls, container_diameter(s) / 2, rng=rng, gap=s["gap"])
    log(f"sample: {len(hulls)} particles (d_eq {1e3 * d.min():.1f}-{1e3 * d.max():.1f} mm), placed loose in "
        f"{wallclock.perf_counter() - t0:.1f} s: column {1e3 * packing.height:.0f} mm, packing fraction "
        f"{packing.packing_fraction:.3f}")
    return dist, hulls, packing


class Packer:
    """The packing run: builds the coarse model and the protocol, and reads the placements."""

    def __init__(self, cfg: dict, hulls, packing, log=print, comm=None):
        """comm: an mpi4py communicator of several ranks to split the particles over (fdem.parallel)."""
        refuse_own_models(cfg, "sample")  # before the meshing
        self.cfg, self.log = cfg, log
        s, p = cfg["sample"], cfg["packing"]
        self.hulls = hulls
        self.R0 = np.array([R for R, _ in packing.placements])
        self.t0 = np.array([t for _, t in packing.placements])
        self.radius = container_diameter(s) / 2
        self.V_s = float(sum(h.volume for h in hulls))
        self.target_e = target_void_ratio(s)
        from fdem.geometry.meshing import generate_polyhedra

        self.particles = generate_polyhedra(hulls, packing.placements, p["h_relative"], order=1, h_relative=True)
        material = {"law": "neo-hookean", "E": p["E"], "nu": p["nu"], "rho": p["rho"]}
        model = bulk_mod.build_bulk_model(self.particles, 1, material, broken=False)
        model, self.added_mass = bulk_mod.with_mass_scaling_above(model, p["mass_scaling_quantile"])
        X = model.layout.X
        top = float(X[:, 2].max()) + s["gap"]
        platens = {"bottom": {**PLATEN.defaults(), "at": "point", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
                   "top": {**PLATEN.defaults(), "at": "point", "point": [0.0, 0.0, top], "normal": [0.0, 0.0, -1.0]}}
        fr = {"particle_particle": p["friction"], "particle_platen": 0.0, "broken_interface": 0.0}
        contact = contact_mod.build_contact(model, self.particles, {**contact_mod.CONTACT.defaults(), "enabled": True,
                                                                    "eps_p": p["penalty_ratio"] * p["E"], "friction": fr}, platens)
        self.platens = contact.platens
        k_wall = 8.0 * contact.eps_p / contact.driver.mean_face_height
        wall = CylinderWall(exterior_triangles(model, self.particles), X, self.radius, k_wall)
        self.run = Run(model, [contact, contact.platens, wall], time={"dt": 0.0, "safety": 0.8},
                       damping={"mass": p["damping"]}, gravity=(0.0, 0.0, -p["gravity"]), threads=cfg["run"]["threads"],
                       name="sample", comm=comm, migrate_every=cfg["run"]["migrate_every"])
        self.model, self.contact = model, contact
        self.mass = float(np.sum(model.mass))
        self.cells_of = [np.flatnonzero(self.particles.particle_of_cell == i) for i in range(len(hulls))]
        self.outcome = "not compacted"
        self.jammed = False  # the rested packing still carries load: it is unloaded
        self.settled_below_target = False
        self.stage_end = {}

    @property
    def wall(self):
        """The run's wall term (on MPI ranks this rank's, which a migration replaces)."""
        return self.run.term("wall")

    # --- measurements --------------------------------------------------------------------------
    def top_z(self) -> float:
        st = self.platens.state("top")
        return float(st["point"][2])

    def void_ratio(self) -> float:
        return void_ratio(math.pi * self.radius ** 2 * self.top_z(), self.V_s)

    def top_stress(self) -> float:
        return float(self.platens.state("top")["normal_force"]) / (math.pi * self.radius ** 2)

    def wall_pressure(self) -> float:
        x = self.run.positions()
        force = self.run.sum(self.wall.kernel.radial_force)
        return force / (2 * math.pi * self.radius * max(float(np.ptp(x[:, 2])), 1e-300))

    def rms_speed(self) -> float:
        return math.sqrt(2.0 * self.run.energies()["Ek"] / self.mass)

    def columns(self, run, e: dict) -> dict:
        return {"height_m": self.top_z(), "void_ratio": self.void_ratio(), "top_stress_Pa": self.top_stress(),
                "rms_speed_m_per_s": math.sqrt(2.0 * e["Ek"] / self.mass)}

    # --- the protocol ----------------------------------------------------------------------------
    def stages(self) -> list[Stage]:
        """settle; compact (to the target void ratio or the compaction stress); rest (gravity off,
        the top platen held, until at rest: a frictionless packing that is not jammed at this
        height rearranges until its contacts carry (almost) nothing); unload, only if the rested
        packing still carries more than twice the rest stress on the top platen or the wall (it
        is jammed: the target is denser than the protocol reaches): the top platen under stress
        control at the rest stress until quiet, and the void ratio reached is reported."""
        p = self.cfg["packing"]
        dt = self.run.dt
        check = max(1, int(round(p["check_interval"] / dt)))
        max_steps = int(math.ceil(p["max_time"] / dt))
        min_steps = 20 * check  # let the motion start before testing for rest
        area = math.pi * self.radius ** 2
        limit = 2 * p["rest_stress"]

        def settled(run):
            if run.step - run.stage_started_at >= min_steps and self.rms_speed() < p["settle_speed"]:
                run.end_stage("settled")

        def start_compaction(run):
            # the top platen comes down to just above the highest particle, then at constant speed to
            # the target height exactly, unless the compaction stress stops it first; a settled
            # column lower than the target height has the platen put at it
            self.z_target = self.V_s * (1 + self.target_e) / area
            z_top = max(float(run.positions()[:, 2].max()) + self.cfg["sample"]["gap"], self.z_target)
            u = np.asarray(self.platens.state("top")["displacement"], dtype=float)
            u[2] -= self.top_z() - z_top
            if z_top > self.z_target:
                target = u - np.array([0.0, 0.0, z_top - self.z_target])
                self.platens.move_to("top", run.solver.time, target, p["platen_speed"], start=u)
            else:
                self.platens.hold("top", run.solver.time, at=u)
                self.settled_below_target = True

        def compacted(run):
            if self.top_z() <= self.z_target * (1 + 1e-12):
                self.outcome = ("target void ratio reached" if not self.settled_below_target else
                                "settled below the target height: the top platen was put at it")
            elif self.top_stress() >= p["compaction_stress"]:
                self.outcome = f"compaction stress {p['compaction_stress']:.3g} Pa reached before the target void ratio"
            else:
                return
            self.platens.hold("top", run.solver.time)
            run.end_stage(self.outcome)

        def start_rest(run):
            run.solver.set_loads(np.zeros((run.model.layout.n_nodes, 3)))  # gravity off

        def rested(run):
            if run.step - run.stage_started_at >= min_steps and self.rms_speed() < p["rest_speed"]:
                self.jammed = self.top_stress() > limit or self.wall_pressure() > limit
                run.end_stage("at rest, jammed" if self.jammed else "at rest")

        def start_unloading(run):
            self.platens.servo("top", p["rest_stress"] * area, p["unload_gain"] / area, p["unload_speed"])

        def unloaded(run):
            quiet = abs(self.top_stress() - p["rest_stress"]) < p["rest_stress"] and self.wall_pressure() < limit
            if run.step - run.stage_started_at >= min_steps and quiet and self.rms_speed() < p["rest_speed"]:
                self.platens.hold("top", run.solver.time)
                if self.outcome == "target void ratio reached" or self.settled_below_target:
                    self.outcome = "jammed at the target height: unloaded to the rest stress"
                run.end_stage("unloaded")

        def mark(name, bounded=True):
            def exit_(run):
                if bounded and run.stop_reason == "":  # the stage's time bound, not its criterion, ended it
                    self.outcome = f"{name} did not end within packing.max_time = {p['max_time']} s"
                self.stage_end[name] = {"step": run.step, "time_s": run.solver.time, "void_ratio": self.void_ratio(),
                                        "top_stress_Pa": self.top_stress(), "wall_pressure_Pa": self.wall_pressure(),
                                        "reason": run.stop_reason or "time bound"}
                run.stop_reason = ""
            return exit_

        # settling need not end (a time bound only stops it): compaction follows in any case
        return [Stage("settle", max_steps=max_steps, exit=mark("settle", bounded=False),
                      actions=[Every(check, settled, at_end=False)]),
                Stage("compact", max_steps=max_steps, enter=start_compaction, exit=mark("compact"),
                      actions=[Every(check, compacted, at_end=False)]),
                Stage("rest", max_steps=max_steps, enter=start_rest, exit=mark("rest"), actions=[Every(check, rested, at_end=False)]),
                Stage("unload", max_steps=max_steps, enter=start_unloading, exit=mark("unload"), skip=lambda run: not self.jammed,
                      actions=[Every(check, unloaded, at_end=False)])]

    def placements(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The final placement of every hull (the best-fit rigid motion of its nodes composed
        with the initial one) and the largest distance of a node from its rigidly moved
        position (the packing's deformation)."""
        X = self.model.layout.X
        x = self.run.positions()
        cn = self.model.layout.cell_nodes
        Rs, ts, worst = [], [], 0.0
        for i, cells in enumerate(self.cells_of):
            nodes = np.unique(cn[cells])
            R1, t1 = rigid.kabsch(X[nodes], x[nodes])
            worst = max(worst, float(np.abs(rigid.apply(R1, t1, X[nodes]) - x[nodes]).max()))
            Rs.append(R1 @ self.R0[i])
            ts.append(R1 @ self.t0[i] + t1)
        return np.array(Rs), np.array(ts), worst


def make_sample(cfg: dict, out_dir, progress: bool | None = False, log=print, comm=None) -> dict:
    """Generates, packs and writes a sample folder; returns the summary (summary.json last).
    comm: an mpi4py communicator of several ranks to split the packing's particles over (every
    rank generates the same particles; rank 0 writes the folder)."""
    s = cfg["sample"]
    t_start = wallclock.perf_counter()
    dist, hulls, packing = generate(s, cfg["run"]["seed"], log)
    packer = Packer(cfg, hulls, packing, log, comm=comm)
    run = packer.run
    run.terms.append(_Columns(packer))
    log(f"sample: packing mesh {run.describe()}")
    check = max(1, int(round(cfg["packing"]["check_interval"] / run.dt)))
    fields_every = 50 * check

    def finalize(r, folder, summary):
        R, t, deform = packer.placements()
        packed = Sample(hulls, R, t, packer.radius, packer.top_z(), seed=cfg["run"]["seed"])
        overlap = packed.largest_overlap()
        shrunk, factors = separation.shrink_to_separate(hulls, R, t, packer.radius, packer.top_z(), cfg["packing"]["clearance"])
        sample = Sample(shrunk, R, t, packer.radius, packer.top_z(), seed=cfg["run"]["seed"])
        sample.info = {"counts": counts(sample, s), "config": cfg}
        t_mesh = wallclock.perf_counter()
        shrink = {"largest_overlap_packed_m": overlap, "particles_shrunk": int(np.sum(factors < 1)),
                  "largest_shrink": float(1 - factors.min()), "void_ratio_packed": packed.void_ratio,
                  "largest_overlap_m": sample.largest_overlap()}
        summary.update({"n_particles": len(sample), "void_ratio": sample.void_ratio, "target_void_ratio": target_void_ratio(s),
                        "outcome": packer.outcome, "height_m": sample.height, "radius_m": sample.radius,
                        **shrink, "largest_rigid_misfit_m": deform,
                        "stages": packer.stage_end, "d50_drawn_m": sample.d50,
                        "contact_buffer_m": packer.contact.buffer})
        if s["mesh_h"] > 0:
            m = sample.mesh(s["mesh_h"], s["mesh_order"], s["h_relative"], msh_path=folder.path / "sample.msh")
            summary["msh_cells"] = int(m.n_cells)
            summary["msh_wall_s"] = wallclock.perf_counter() - t_mesh
        from fdem.experiments import sample_figures

        sample_figures.plot_psd(folder.partial("psd.png"), dist, sample.d_eq)
        sample_figures.plot_sample(folder.partial("sample.png"), sample)
        sample.info["packing"] = {**packer.stage_end, "outcome": packer.outcome, "largest_rigid_misfit_m": deform, **shrink}
        sample.save(folder.path)  # written before summary.json: the summary marks the folder complete
        summary["total_wall_s"] = wallclock.perf_counter() - t_start

    return run.run(out_dir, packer.stages(), history_every=check, field_every=fields_every, progress=progress,
                   config_text=config.dumps(cfg), finalize=finalize, command="sample",
                   title=f"fdem sample: packing {len(hulls)} particles")


class _Columns(Term):
    """The packing's own history columns (a Python-only term of the run)."""
    name = "packing"

    def __init__(self, packer):
        self.packer = packer

    def columns(self, run, e):
        return self.packer.columns(run, e)

    def distribute(self, partition):
        """Its columns come from the platens and the energies, which the run sums over the ranks."""
        return self


def counts(sample: Sample, s: dict) -> dict:
    return {"particles": len(sample), "d_eq_min_m": float(sample.d_eq.min()), "d_eq_max_m": float(sample.d_eq.max())}


def add_parser(sub, common) -> None:
    p = sub.add_parser("sample", help="granular sample: random polyhedra, Rosin-Rammler sizes, packed in a cylinder (Sect. 4.1)")
    common(p, "results/sample")
    p.add_argument("--preset", choices=list(PRESETS), default=None, help="container size preset (sample.preset)")
    p.add_argument("--dry-run", action="store_true", help="print the counts, memory and projected cost; make nothing")
    p.set_defaults(func=_command, mpi=True)  # the packing's particles split over the ranks


def _command(args) -> int:
    sets = list(args.set) + ([f"sample.preset={args.preset!r}".replace("'", '"')] if args.preset else [])
    cfg = config.load(SCHEMA, args.config, sets, args.seed)
    if args.dry_run:
        from fdem.samples import projection

        print(projection.report(cfg))
        return 0
    from mpi4py import MPI

    from fdem.parallel.partition import abort_on_error

    comm = MPI.COMM_WORLD  # under mpirun -n N: the packing's particles split over the N ranks
    with abort_on_error(comm):
        s = make_sample(cfg, args.out, progress=False if args.no_progress or comm.Get_rank() else None,
                        log=print if comm.Get_rank() == 0 else (lambda *a: None), comm=comm)
    if comm.Get_rank() != 0:
        return 0
    print(f"sample: {s['n_particles']} particles, void ratio {s['void_ratio']:.4f} (target {s['target_void_ratio']}; "
          f"{s['outcome']}), height {1e3 * s['height_m']:.1f} mm, largest overlap {1e6 * s['largest_overlap_packed_m']:.1f} um "
          f"removed by shrinking {s['particles_shrunk']} particles by at most {100 * s['largest_shrink']:.2f} %, "
          f"{s['steps']} steps in {s['total_wall_s']:.0f} s")
    print(f"output: {args.out}/ (sample.json, sample.msh, psd.png, sample.png, history.csv, fields.pvd, summary.json)")
    return 0
