"""Single-particle crushing test (paper Sect. 3, Fig. 3): a breakable particle between two
rigid platens, the bottom one fixed, the top one moving down; the top platen force against its
travel, the CIEs broken per 0.04 mm of travel, the fracture sequence coloured by fragment.

    cfg = config.load(crushing.CRUSH, path, overrides, seed)
    summary = run_crush(cfg, "results/crush")

The loading (config section ``crush``): the top platen's speed rises smoothly from 0 over
``ramp`` seconds (no impact), then stays at ``speed``. The run stops ``post_failure_strain`` x
height of travel after the particle failed -- the top force dropped below ``stop_fraction`` of
its peak after at least one CIE broke -- or at ``max_strain`` x height of travel. The peak
force before the failure is the particle's crushing force F of Eq. (13), d the platen distance
at that moment. docs/crushing.md compares the default run with the paper.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from fdem import config
from fdem.analysis import fragments
from fdem.config.params import Param, Schema, Section, at_least, interval, nonnegative, positive
from fdem.errors import ConfigError
from fdem.fem import dolfinx_backend
from fdem.geometry.meshing import MESH
from fdem.physics.bulk import MATERIAL
from fdem.physics.cohesive import COHESIVE
from fdem.physics.contact import CONTACT
from fdem.physics.platens import PLATEN
from fdem.run import output
from fdem.run.driver import DAMPING, OUTPUT, RUN, TIME, Run, intervals
from fdem.run.stages import Stage

STAGE_LETTERS = "abcdef"


WHY_BOUNDS = ("fdem crush: crushing.md and the Weibull campaign were measured at the bounds' step; the assembled "
              "one is 10 % longer (52,136 instead of 56,974 steps) and changes the fragment pattern of the default run")


def _check_crush(c: dict, cfg: dict) -> None:
    if not cfg["cohesive"]["enabled"]:
        raise ConfigError("fdem crush needs cohesive.enabled = true (for an unbreakable particle set "
                          "cohesive.breakable = \"none\")")


CRUSH_LOADING = Section({
    "speed": Param(0.5, "m/s", "top platen speed", positive,
                   "chosen: E_k/W < 1e-3 at 0.5 mm of travel on the unbreakable sphere (docs/crushing.md); the paper gives no rate"),
    "ramp": Param(1e-3, "s", "the speed rises smoothly from 0 over this time (no impact)", nonnegative, "chosen (docs/crushing.md)"),
    "max_strain": Param(0.03, "-", "stop at this platen travel / initial particle height", interval(0.0, 0.5, True, True),
                        "chosen; the platens would meet at 0.5"),
    "stop_fraction": Param(0.3, "-", "failed: top force below this fraction of the peak after a CIE broke",
                           interval(0.0, 1.0, True, True), "chosen"),
    "post_failure_strain": Param(0.001, "-", "travel / height run on after the failure (the post-peak curve)", nonnegative,
                                 "chosen"),
    "snapshot_every": Param(10, "-", "keep the state of every n-th history row for the fracture pictures", at_least(1)),
}, doc="The crushing test's loading and stop criterion (fdem.experiments.crushing).", validate=_check_crush)

# The grains' CIE parameters calibrated on the crushing sphere; the triaxial tests use the same grains.
CALIBRATED = {"ft_mean": 6e6, "GIc": 20.0, "GIIc": 100.0}
WHY_CALIBRATED = ("calibrated toward the paper's Fig. 3a, its Table 1 being lost: with the base f_t, G_IC, G_IIC the sphere "
                  "peaks at 38.8 kN (3.1 x the paper's 12.4 kN) in one piece; with f_t = 6 MPa and G/5 at 19.4 kN in three or "
                  "four major pieces (docs/crushing.md)")
WHY_DAMPED = ("chosen: damps the particle's bounce between the two platen contacts (3.7 kHz measured on the default run; "
              "damping ratio c/(2 omega) = 4 %) at a drag c m v / 2 = 0.15 kN, 0.8 % of the peak (docs/crushing.md)")

CRUSH = Schema({
    "mesh": MESH.with_defaults("fdem crush: CIEs need the broken layout", layout="broken"),
    "material": MATERIAL,
    "time": TIME.without("duration").with_defaults(WHY_BOUNDS, step_estimate="bounds"),  # duration: from crush.max_strain
    "damping": DAMPING.with_defaults(WHY_DAMPED, mass=2000.0),
    "cohesive": COHESIVE.with_defaults(WHY_CALIBRATED, **CALIBRATED).with_defaults(
        "fdem crush: a breakable particle", enabled=True),
    "contact": CONTACT.with_defaults("fdem crush: the platens act through the contact", enabled=True),
    "output": OUTPUT.with_defaults("fdem crush: 0 = max travel / 2000 (history) and / 40 (fields) of travel",
                                   history_interval=0.0, field_interval=0.0),
    "run": RUN,
    "crush": CRUSH_LOADING,
})


SCHEMAS = {"crush": CRUSH}


@dataclass
class Snapshot:
    """State kept for the fracture pictures: node positions and removed CIEs at a history row."""
    row: int
    travel: float
    force: float
    x: np.ndarray  # (n_nodes, 3) float32
    broken: np.ndarray  # (n_cie,) bool


def resolved_run_config(cfg: dict, height: float) -> dict:
    """The generic run configuration of a crushing test: the two platens (bottom fixed at the
    particle's lowest point, top at its highest moving down along -z), the duration of the
    maximum travel and the output intervals in travel."""
    c = cfg["crush"]
    speed, ramp = c["speed"], c["ramp"]
    max_travel = c["max_strain"] * height
    run = copy.deepcopy(cfg)
    del run["crush"]
    # u(t) = speed (t - ramp/2) after the ramp, and u(t) >= speed (t - ramp/2) within it
    # (fdem.physics.platens.platen_path): this duration reaches the maximum travel
    run["time"]["duration"] = max_travel / speed + 0.5 * ramp
    out = run["output"]
    if out["history_interval"] == 0:
        out["history_interval"] = max_travel / 2000 / speed
    if out["field_interval"] == 0:
        out["field_interval"] = max_travel / 40 / speed
    run["platens"] = {
        "bottom": {**PLATEN.defaults(), "at": "z_min"},
        "top": {**PLATEN.defaults(), "at": "z_max", "velocity": [0.0, 0.0, -speed], "ramp": ramp},
    }
    run["boundary"] = {}
    return run


class CrushRun:
    """The crushing test: a Run of the particle with two platens, the stop criterion and the
    snapshots as an observer of the history, and the figures at the end."""

    command_name = "crush"

    def __init__(self, cfg: dict):
        _check_crush(cfg["crush"], cfg)
        self.crush_cfg = cfg["crush"]
        self.user_cfg = cfg
        self.engine = Run.from_config(resolved_run_config(cfg, cfg["mesh"]["diameter"]), name="crush")
        self.engine.row_view = self.lead_columns
        self.solver, self.model, self.particles = self.engine.solver, self.engine.model, self.engine.particles
        self.cohesive = self.engine.cohesive
        self.dt, self.dt_stable, self.threads = self.engine.dt, self.engine.dt_stable, self.engine.threads
        # the duration and output intervals follow from the particle's real height
        self.height = float(np.ptp(self.model.layout.X[:, 2]))
        self.cfg = resolved_run_config(cfg, self.height)
        self.max_travel = self.crush_cfg["max_strain"] * self.height
        self.peak = (0.0, 0.0, -1)  # force, travel, history row
        self.failure_travel = math.nan
        self.stop_reason = "maximum travel"
        self.snapshots: list[Snapshot] = []
        self._row = -1

    def describe(self) -> str:
        return self.engine.describe()

    def run(self, out_dir, progress: bool | None = None, config_text: str | None = None) -> dict:
        T = self.cfg["time"]["duration"]
        hist_every, field_every = intervals(T, self.cfg["output"], self.dt)
        return self.engine.run(out_dir, [Stage("load", duration=T)], hist_every, field_every, observers=[self.observe],
                               progress=progress, config_text=config_text or config.dumps(self.user_cfg),
                               finalize=self.finalize, command="crush")

    # --- the run -----------------------------------------------------------------------------
    def top_force_travel(self, row: dict) -> tuple[float, float]:
        return row["force_N"], row["platen_disp_m"]

    @staticmethod
    def lead_columns(row: dict) -> dict:
        """The history row led by the crushing test's own columns: platen travel, top platen
        force and the number of broken (removed) CIEs."""
        head = {"time_s": row["time_s"], "platen_disp_m": -row["platen_top_disp_z_m"],
                "force_N": row["platen_top_normal_force_N"], "broken": row.get("broken_cie", 0)}
        return {**head, **{k: v for k, v in row.items() if k not in head}}

    def observe(self, run: Run, row: dict) -> None:
        self._row += 1
        force, travel = self.top_force_travel(row)
        c = self.crush_cfg
        failed = not math.isnan(self.failure_travel)
        if not failed and force > self.peak[0]:
            self.peak = (force, travel, self._row)
        broken = row.get("broken_cie", 0)
        if not failed and broken > 0 and travel > self.peak[1] and force < c["stop_fraction"] * self.peak[0]:
            self.failure_travel = travel
            failed = True
        stop = failed and travel >= self.failure_travel + c["post_failure_strain"] * self.height
        if stop:
            self.stop_reason = "failed"
            run.end_stage("failed")
        if self._row % c["snapshot_every"] == 0 or stop or (failed and travel == self.failure_travel):
            self._snapshot(force, travel)

    def _snapshot(self, force: float, travel: float) -> None:
        broken = self.cohesive.broken.copy() if self.cohesive is not None else np.zeros(0, dtype=bool)
        self.snapshots.append(Snapshot(self._row, travel, force, np.asarray(self.solver.x, dtype=np.float32).copy(), broken))

    def fragment_labels(self, broken: np.ndarray) -> np.ndarray:
        return self.engine.fragment_labels(broken)

    # --- results -----------------------------------------------------------------------------
    def finalize(self, run: Run, folder: output.RunFolder, summary: dict) -> None:
        rows = run.rows
        from fdem.experiments import crushing_figures as crush_figures

        if self.snapshots[-1].row != self._row:  # the last state (maximum travel)
            last = rows[-1]
            self._snapshot(*self.top_force_travel(last))
        force = np.array([r["platen_top_normal_force_N"] for r in rows])
        travel = np.array([-r["platen_top_disp_z_m"] for r in rows])
        time = np.array([r["time_s"] for r in rows])
        n_cells = self.model.n_cells
        coh = self.cohesive
        broken = coh.broken if coh is not None else np.zeros(0, bool)
        labels = self.fragment_labels(broken)
        volume = dolfinx_backend.cell_volumes(self.particles.mesh)
        fractions = fragments.fragment_volume_fractions(labels, volume)
        F, d_peak, i_peak = self.peak
        gap0 = self.height
        W = np.array([r["W_J"] for r in rows])
        Ek = np.array([r["Ek_J"] for r in rows])
        # quasi-static check on the loading branch (force >= 10 % of the peak up to the peak; the
        # first contact of a faceted sphere is a vertex and carries almost no work)
        pre = (np.arange(len(rows)) <= max(i_peak, 0)) & (force >= 0.1 * F) & (W > 0)
        ek_ratio = float(np.max(Ek[pre] / W[pre])) if pre.any() else math.nan
        ek_peak = float(Ek[i_peak] / W[i_peak]) if i_peak >= 0 and W[i_peak] > 0 else math.nan
        bottom = np.array([r["platen_bottom_normal_force_N"] for r in rows])
        break_time = np.asarray(coh.elements.break_time) if coh is not None else np.zeros(0)
        break_travel = np.interp(break_time[broken], time, travel) if broken.any() else np.zeros(0)
        summary.update({
            "peak_force_N": F,
            "disp_at_peak_m": d_peak,
            "platen_distance_at_peak_m": gap0 - d_peak,
            "sigma_Pa": F / (gap0 - d_peak) ** 2,  # Eq. (13)
            "height_m": gap0,
            "diameter_m": self.user_cfg["mesh"]["diameter"] if self.user_cfg["mesh"]["shape"] == "sphere" else gap0,
            "failed": bool(not math.isnan(self.failure_travel)),
            "stop_reason": self.stop_reason,
            "failure_travel_m": self.failure_travel if not math.isnan(self.failure_travel) else None,
            "final_travel_m": float(travel[-1]),
            "n_cie": coh.n_cie if coh is not None else 0,
            "n_cie_subtriangles": (coh.n_cie * (4 if self.cfg["mesh"]["order"] == 2 else 1)) if coh is not None else 0,
            "n_broken": int(broken.sum()),
            "n_fragments": int(labels.max() + 1),
            "n_major_fragments": int(np.sum(fractions >= 0.05)),
            "fragment_volume_fractions": [float(v) for v in fractions],
            "Ek_over_W_max_before_peak": ek_ratio,
            "Ek_over_W_at_peak": ek_peak,
            "bottom_force_at_peak_N": float(bottom[i_peak]) if i_peak >= 0 else math.nan,
            "seed": self.user_cfg["run"]["seed"],
            "mesh_h_m": float(self.cfg["mesh"]["h"]),
            **self.crack_orientation(broken, labels, volume),
        })
        stages = self.stages(force, travel, i_peak)
        crush_figures.plot_force_displacement(
            folder.partial("force_displacement.png"), travel, force, break_travel,
            stages=[(s, self.snapshots[k].travel) for s, k in stages],
            title=f"fdem crush: d = {1e3 * summary['diameter_m']:.0f} mm, {n_cells} P{self.cfg['mesh']['order']} tets, "
                  f"seed {summary['seed']}")
        if coh is not None:
            face_mask = self.face_masks()
            pics = []
            for s, k in stages:
                snap = self.snapshots[k]
                lab = self.fragment_labels(snap.broken)
                pics.append({"label": f"{s}: {1e3 * snap.travel:.3f} mm, {1e-3 * snap.force:.1f} kN",
                             "x": snap.x.astype(float), "face_mask": face_mask(snap.broken), "fragment": lab})
            crush_figures.render_fracture_sequence(folder.partial("fracture_sequence.png"),
                                                   self.model.layout.cell_nodes, pics)
            # the same with every fragment moved away from the particle's centre by half its
            # centroid offset, so that the pieces of the last stages show
            crush_figures.render_fracture_sequence(folder.partial("fracture_sequence_exploded.png"),
                                                   self.model.layout.cell_nodes, pics, explode=0.5)
        summary["stages"] = {s: {"travel_m": self.snapshots[k].travel, "force_N": self.snapshots[k].force}
                             for s, k in stages}

    def stages(self, force: np.ndarray, travel: np.ndarray, i_peak: int) -> list[tuple[str, int]]:
        """Snapshots at the stages of the curve (Fig. 3b): half the peak on the way up, the
        first CIE removal (if well before the peak), the peak, the failure (force below stop_fraction of the peak), the
        end. Each is the nearest kept snapshot; duplicates dropped, in order of travel."""
        snaps = self.snapshots
        t = np.array([s.travel for s in snaps])
        wanted = []
        F = self.peak[0]
        up = np.flatnonzero((np.arange(len(force)) <= i_peak) & (force >= 0.5 * F)) if i_peak >= 0 else []
        if len(up):
            wanted.append(travel[up[0]])
        first_break = next((s.travel for s in snaps if s.broken.any()), None)
        if first_break is not None and first_break < 0.97 * self.peak[1]:  # else it is the peak's picture
            wanted.append(first_break)
        wanted.append(self.peak[1])
        if not math.isnan(self.failure_travel):
            wanted.append(self.failure_travel)
        wanted.append(snaps[-1].travel)
        picks = []
        for w in sorted(wanted):
            k = int(np.argmin(np.abs(t - w)))
            if k not in picks:
                picks.append(k)
        return [(STAGE_LETTERS[i], k) for i, k in enumerate(picks[:len(STAGE_LETTERS)])]

    def face_masks(self):
        """A function: removed-CIE flags -> (n_cells, 4) faces to draw (exterior + crack faces)."""
        from fdem.physics.contact import exterior_faces

        vertices = dolfinx_backend.cell_vertices(self.particles.mesh)
        ext_cells, ext_faces = exterior_faces(vertices, np.asarray(self.particles.particle_of_cell))
        base = np.zeros((self.model.n_cells, 4), dtype=bool)
        base[ext_cells, ext_faces] = True
        cie_face = self.cohesive.local_facets

        def mask(broken: np.ndarray) -> np.ndarray:
            m = base.copy()
            cells = self.cohesive.cells[broken]
            faces = cie_face[broken]
            m[cells[:, 0], faces[:, 0]] = True
            m[cells[:, 1], faces[:, 1]] = True
            return m

        return mask

    def crack_orientation(self, broken: np.ndarray, labels: np.ndarray, volume: np.ndarray) -> dict:
        """How the particle split: the fraction of the removed CIE area whose normal lies within
        30 degrees of the horizontal plane (cracks in meridional planes contain the loading axis;
        1/2 for random orientations), and the tilt of the line joining the centroids of the two
        largest fragments against the horizontal plane (0 = split by a meridional plane)."""
        out = {"broken_area_meridional_fraction": None, "split_tilt_deg": None}
        if self.cohesive is None or not broken.any():
            return out
        X = self.model.layout.X
        nodes = np.asarray(self.cohesive.elements.nodes)[broken, 0, :3]  # side A corners
        p = X[nodes]
        nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        area = 0.5 * np.linalg.norm(nrm, axis=1)
        nz = np.abs(nrm[:, 2]) / np.maximum(2 * area, 1e-300)
        out["broken_area_meridional_fraction"] = float(area[nz < 0.5].sum() / area.sum())
        n_frag = labels.max() + 1
        if n_frag >= 2:
            vol = np.bincount(labels, weights=volume)
            big = np.argsort(vol)[::-1][:2]
            cn = self.model.layout.cell_nodes[:, :4]
            cc = X[cn].mean(axis=1)
            c = [np.average(cc[labels == f], axis=0, weights=volume[labels == f]) for f in big]
            d = c[1] - c[0]
            out["split_tilt_deg"] = float(np.degrees(np.arcsin(abs(d[2]) / np.linalg.norm(d))))
        return out


def run_crush(cfg: dict, out_dir, progress: bool | None = False) -> dict:
    """One crushing test from a CRUSH configuration; writes the run folder and returns the
    summary (summary.json is written last)."""
    return CrushRun(cfg).run(out_dir, progress=progress, config_text=config.dumps(cfg))


def add_parser(sub, common) -> None:
    p = sub.add_parser("crush", help="single-particle crushing test (paper Sect. 3, Fig. 3): the main demo")
    common(p, "results/crush")
    p.set_defaults(func=_command)


def _command(args) -> int:
    from fdem.cli import report_energies

    cfg = config.load(CRUSH, args.config, args.set, args.seed)
    run = CrushRun(cfg)
    print(f"fdem crush: {run.describe()}; top platen {cfg['crush']['speed']:g} m/s, "
          f"up to {1e3 * run.max_travel:.2f} mm of travel")
    s = run.run(args.out, progress=False if args.no_progress else None, config_text=config.dumps(cfg))
    print(report_energies(s))
    frac = ", ".join(f"{100 * v:.1f}" for v in s["fragment_volume_fractions"][:5])
    print(f"crushing: peak force {1e-3 * s['peak_force_N']:.2f} kN at {1e3 * s['disp_at_peak_m']:.3f} mm "
          f"(sigma = F/d^2 = {1e-6 * s['sigma_Pa']:.2f} MPa), {s['stop_reason']} at {1e3 * s['final_travel_m']:.3f} mm; "
          f"{s['n_broken']} of {s['n_cie']} CIEs broken, {s['n_fragments']} fragments ({s['n_major_fragments']} of >= 5 % "
          f"volume; largest {frac} %); max E_k/W before the peak {s['Ek_over_W_max_before_peak']:.2e}")
    print(f"output: {args.out}/ (summary.json, history.csv, force_displacement.png, fracture_sequence[_exploded].png, "
          f"energy.png, fields.pvd, config.toml)")
    return 0
