"""Cohesive interface elements (CIEs) of breakable particles (paper Sect. 2.3): the parameters
(penalties Eq. 4-5, strengths Eq. 6, fracture energies Eq. 9-10), per-CIE lognormal tensile
strengths, and the C++ force term (fdem::cohesive::Elements: cohesive/elements.hpp and the law
cohesive/law.hpp; theory in docs/cohesive-elements.md and docs/cohesive-law.md).

facet tables (fdem.fem.dolfinx_backend) + config section ``cohesive`` -> CohesiveModel
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fdem import _kernels
from fdem.config.params import Param, Section, interval, nonnegative, one_of, positive
from fdem.errors import ConfigError, InternalError
from fdem.physics.term import Term, kernel_params

MIXED_MODE_LAWS = {"power-law": _kernels.cohesive.MixedMode.PowerLaw,
                   "benzeggagh-kenane": _kernels.cohesive.MixedMode.BenzeggaghKenane}


def _check_breakable(spec: str) -> str | None:
    b = spec.strip().lower()
    if b in ("all", "none", ""):
        return None
    if all(t.strip().isdigit() for t in b.split(",")):
        return None
    return "must be 'all', 'none' or comma-separated particle indices such as '0,2'"


_check_breakable.text = '"all", "none" or indices'


def _check_cohesive(c: dict, cfg: dict) -> None:
    # the shear strength at the tension cut-off of Eq. (6) must stay positive
    phi = math.radians(c["phi_i_deg"])
    c_over_ft = c["c"] / c["ft_mean"] if c["c"] > 0 else c["fc_over_ft"] * (1 - math.sin(phi)) / (2 * math.cos(phi))
    if not c_over_ft > math.tan(phi):
        raise ConfigError(f"cohesive: the cohesion ({c_over_ft:.3g} f_t) must exceed f_t tan(phi_i) ({math.tan(phi):.3g} f_t), "
                          "else the shear strength of Eq. (6) at the tension cut-off is <= 0; raise cohesive.c or "
                          "cohesive.fc_over_ft, or lower cohesive.phi_i_deg")
    if c["enabled"] and "mesh" in cfg and cfg["mesh"]["layout"] != "broken":
        raise ConfigError("cohesive.enabled = true needs mesh.layout = 'broken' (every tet owns its nodes; unbreakable "
                          "particles are merged back to a continuous space)")


COHESIVE = Section({
    "enabled": Param(False, doc="CIEs on the interior facets of the breakable particles (needs mesh.layout = \"broken\")"),
    "breakable": Param("all", doc='"all", "none" or comma-separated particle indices ("0,2"); the others are unbreakable',
                       check=_check_breakable),
    "alpha": Param(50.0, "-", "penalty factor of Eq. (4)-(5), k_n = alpha E / l_e, k_s = alpha G / l_e (>> 1)", positive,
                   "Turon et al. 2007 (alpha >= 50); measured: the crushing peak at 50 is within 2.1 % of that at 500 (docs/convergence.md)"),
    "l_e": Param(0.0, "m", "element size of Eq. (4)-(5); 0 = the mean tet edge length of the breakable particles", nonnegative,
                 "paper Sect. 2.3: the average mesh size"),
    "ft_mean": Param(11e6, "Pa", "mean tensile strength f_t of the CIEs (lognormal)", positive, "docs/sources.md [S1]"),
    "ft_cov": Param(0.2, "-", "coefficient of variation of the lognormal f_t", nonnegative,
                    "assumption: the paper's value (Table 1) is lost"),
    "c": Param(0.0, "Pa", "cohesion; 0 = per CIE from f_t: c = (f_c/f_t) f_t (1 - sin phi_i) / (2 cos phi_i)", nonnegative,
               "paper Sect. 3"),
    "fc_over_ft": Param(15.0, "-", "f_c / f_t of that relation", positive, "paper Sect. 3"),
    "phi_i_deg": Param(50.0, "deg", "internal friction angle phi_i (Eq. 6)", interval(0.0, 90.0, False, True), "paper Sect. 3"),
    "phi_f_deg": Param(30.0, "deg", "fracture (residual) friction angle phi_f (Eq. 7); also the default friction of the fracture "
                       "faces in contact (contact.friction.broken_interface)", interval(0.0, 90.0, False, True),
                       "docs/sources.md [S1]"),
    "GIc": Param(100.0, "J/m^2", "mode I critical energy release rate", positive, "docs/sources.md [S1]"),
    "GIIc": Param(500.0, "J/m^2", "mode II critical energy release rate", positive, "docs/sources.md [S1]"),
    "mixed_mode": Param("power-law", doc="mixed-mode criterion: the paper's power law (Eq. 9) or Benzeggagh-Kenane",
                        check=one_of("power-law", "benzeggagh-kenane"), source="paper Eq. (9); B-K: Camanho & Davila 2002"),
    "beta": Param(1.0, "-", "power-law exponent of Eq. (9) (1 = linear criterion)", positive,
                  'paper: "between 1 and 2"'),
    "eta": Param(2.0, "-", "Benzeggagh-Kenane exponent (mixed_mode = benzeggagh-kenane only)", positive, "assumption"),
    "correlation_length": Param(0.0, "m", "correlation length of a lognormal random field of the strengths (weak zones "
                                "spanning several CIEs, fdem.physics.strength_field); 0 = independent draws per CIE",
                                nonnegative, "ours: issue, realistic grain-strength statistics"),
    "energy_scaling": Param("none", doc='fracture energies of CIEs whose strength is drawn away from the mean: "none" '
                            '(G_IC, G_IIC the same for all; a strength above the snap-back limit sqrt(2 G k) is truncated '
                            'to it and counted, strengths_truncated) or "hillerborg" (G_IC, G_IIC of each CIE scale with '
                            '(f_t / ft_mean)^2, (c / c_mean)^2: every CIE keeps the characteristic length E G / f_t^2 of the '
                            'mean one, and none snaps back)', check=one_of("none", "hillerborg"),
                            source="ours; Hillerborg et al. 1976, docs/sources.md [S39]"),
    "numbering": Param("cell", doc='order of the CIEs: "cell" (sorted by their cells, so that the gather of their forces '
                       'reads nearby memory: 1.6x faster per CIE at 100k P1 tets) or "facet" (dolfinx\'s facet order, '
                       'the default until 2026-12-16); each facet keeps its strength, the sums run in another order',
                       check=one_of("facet", "cell"),
                       source="ours: docs/performance.md, \"Cohesive interface elements\""),
}, doc="Cohesive interface elements of breakable particles, paper Sect. 2.3 (fdem.physics.cohesive).",
   validate=_check_cohesive)


def mean_element_size(X: np.ndarray, cell_nodes: np.ndarray, cells=None) -> float:
    """l_e of Eq. (3)-(5): the mean bulk element size, defined as the mean over the elements of
    each tet's mean edge length (the 6 edges between its corner nodes; gmsh's target size h is
    an edge length). ``cells`` restricts the mean to a subset (the breakable particles)."""
    cn = cell_nodes[:, :4] if cells is None else cell_nodes[cells, :4]
    if len(cn) == 0:
        raise ConfigError("no elements to take the mean element size over")
    x = X[cn]                                                         # (n, 4, 3)
    i, j = np.triu_indices(4, 1)
    return float(np.linalg.norm(x[:, i] - x[:, j], axis=2).mean())


def penalty_stiffness(E: float, nu: float, alpha: float, l_e: float) -> tuple[float, float]:
    """Eq. (4)-(5): k_n = alpha E / l_e, k_s = alpha G / l_e with G = E / (2 (1 + nu)) [Pa/m]."""
    if not (math.isfinite(alpha) and alpha > 0):
        raise ConfigError(f"cohesive.alpha (penalty factor of Eq. 4-5) must be > 0, got {alpha}")
    if not (math.isfinite(l_e) and l_e > 0):
        raise ConfigError(f"cohesive.l_e (element size of Eq. 4-5) must be > 0, got {l_e}")
    G = E / (2.0 * (1.0 + nu))
    return alpha * E / l_e, alpha * G / l_e


def effective_modulus_eq3(E: float, kn: float, l_e: float) -> float:
    """Eq. (3): E_eff = E / (1 + E / (k_n l_e)); with Eq. (4), E / (1 + 1/alpha)."""
    return E / (1.0 + E / (kn * l_e))


def sample_strengths(mean: float, cov: float, n: int, seed: int) -> np.ndarray:
    """n lognormal tensile strengths of the given mean [Pa] and coefficient of variation,
    reproducible per seed (C++ sampler: mt19937_64 and Box-Muller, see strength_sampling.hpp)."""
    try:
        return _kernels.cohesive.sample_lognormal(float(mean), float(cov), int(n), int(seed))
    except ValueError as e:
        raise ConfigError(f"cohesive: {e}") from None


def breakable_particles(spec: str, n_particles: int) -> np.ndarray:
    """Boolean mask (n_particles,) from the config string: "all", "none" or a comma-separated
    list of particle indices (0-based, in ParticleMesh order)."""
    s = spec.strip().lower()
    mask = np.zeros(n_particles, dtype=bool)
    if s == "all":
        mask[:] = True
        return mask
    if s in ("none", ""):
        return mask
    try:
        ids = [int(t) for t in s.split(",")]
    except ValueError:
        raise ConfigError(f"cohesive.breakable must be 'all', 'none' or comma-separated particle "
                          f"indices such as '0,2', got {spec!r}") from None
    for i in ids:
        if not 0 <= i < n_particles:
            raise ConfigError(f"cohesive.breakable: particle {i} does not exist "
                              f"(the mesh has particles 0..{n_particles - 1})")
        mask[i] = True
    return mask


# Cost of one CIE per step (traction and forces; three-node faces), measured with `fdem
# bench-ranks` on the demo triaxial (docs/parallel.md, "Balance"); six-node faces are taken as
# twice it (not measured).
CIE_SECONDS = 8.5e-8


@dataclass(eq=False)
class CohesiveModel(Term):
    """The CIEs of a run, a force term.

    elements   fdem._kernels.cohesive.Elements: the C++ term, live (the solver advances it)
    cells      (n_cie, 2) int32, the cells of side A (0) and side B (1) of every CIE
    local_facets (n_cie, 2) the CIE's local face in each of its cells (face f is opposite
               vertex f), when built from the mesh's facet tables
    l_e        element size of Eq. (4)-(5) [m]; kn, ks penalties [Pa/m]; alpha
    ft, c      (n_cie,) tensile strength and cohesion of every CIE [Pa]
    """
    elements: object
    cells: np.ndarray
    l_e: float
    kn: float
    ks: float
    alpha: float
    ft: np.ndarray
    c: np.ndarray
    local_facets: np.ndarray | None = None
    truncated: int = 0  # strengths truncated to the snap-back limit (fracture_energies)
    global_index: np.ndarray | None = None  # an MPI rank's CIEs: their numbers in the whole model (distribute)
    inputs: dict | None = None  # what the kernel was built from (distribute rebuilds it on a subset)
    whole: "CohesiveModel | None" = None  # an MPI rank's CIEs: the whole model they were taken from (migrate)

    name = "cohesive"

    @property
    def kernel(self):
        # an MPI rank's share is installed even when empty: a migration may bring CIEs to it, and
        # a rank's model of some particles may hold none (the solver's terms stay the same on
        # every rank and through every migration)
        return self.elements if self.n_cie or self.whole is not None else None

    @property
    def n_cie(self) -> int:
        return int(self.cells.shape[0])

    def effective_modulus(self, E: float) -> float:
        """Eq. (3) for this penalty."""
        return effective_modulus_eq3(E, self.kn, self.l_e)

    def omega2(self, mass: np.ndarray) -> float:
        """Bound of the highest squared frequency of the CIE springs alone (see
        cohesive::Elements::omega2_bound); add it to the bulk's for the time step."""
        return float(self.elements.omega2_bound(np.ascontiguousarray(mass))) if self.n_cie else 0.0

    def columns(self, run, e: dict) -> dict:
        c = self.elements
        # an MPI rank's share, summed over the ranks (run.sum: itself on one process)
        n_cie, n_broken, area, stored = run.sum(np.array([self.n_cie, c.n_broken, c.broken_area, self.energy()["stored"]], dtype=float))
        return {"Ed_J": e["Ed"], "Ef_J": e["Ef"], "Es_cie_J": float(stored), "broken_cie": int(n_broken),
                "broken_fraction": float(n_broken) / max(float(n_cie), 1.0), "broken_area_m2": float(area)}

    def distribute(self, partition) -> "CohesiveModel":
        """The CIEs of this rank's particles (their strengths those of the whole model): the
        contact reads their removals through partition.cohesive."""
        from dataclasses import replace

        if self.inputs is None:
            raise ConfigError("cohesive: this model was not built by build_cohesive; it cannot be split over MPI ranks")
        keep = np.flatnonzero(partition.cell_owner[self.cells[:, 0]] == partition.rank)
        local = replace(self, elements=_elements(self.inputs, keep), cells=np.ascontiguousarray(self.cells[keep]), ft=self.ft[keep], c=self.c[keep],
                        local_facets=None if self.local_facets is None else self.local_facets[keep],
                        global_index=keep.astype(np.int32), inputs=None, whole=self)
        partition.cohesive = local
        return local

    def migrate(self, run, old, new) -> "CohesiveModel":
        """The CIEs of this rank's particles after a migration, with their state (damage, slip,
        removal, energies): each CIE's record comes from the rank that advanced it."""
        if self.whole is None:
            raise ConfigError("cohesive: only an MPI rank's share of a model can migrate")
        local = self.whole.distribute(new)
        size = local.elements.record_bytes
        mine = np.frombuffer(self.elements.pack_records(np.arange(self.n_cie, dtype=np.int32)), dtype=np.uint8).reshape(-1, size)
        moving = new.cell_owner[self.cells[:, 0]] != new.rank  # this rank's CIEs that leave it
        came = dict(enumerate(new.comm.allgather((self.global_index[moving], mine[moving]))))
        came[new.rank] = (self.global_index, mine)  # and those it keeps
        rows = np.zeros((local.n_cie, size), dtype=np.uint8)
        filled = np.zeros(local.n_cie, dtype=bool)
        slot = np.full(self.whole.n_cie, -1, dtype=np.int64)  # global CIE -> its row here
        slot[local.global_index] = np.arange(local.n_cie)
        for idx, rec in came.values():
            k = slot[idx]
            rows[k[k >= 0]] = rec[k >= 0]
            filled[k[k >= 0]] = True
        if not filled.all():
            raise InternalError(f"cohesive: rank {new.rank} received no state for {int(np.sum(~filled))} of its CIEs")
        local.elements.unpack_records(rows.tobytes(), np.arange(local.n_cie, dtype=np.int32))
        return local

    def particle_work(self, run) -> np.ndarray:
        """The CIEs this rank advances (a rank's share holds its particles' only), by the particle of side A."""
        n = int(run.particles.n_particles)
        if not self.n_cie:
            return np.zeros(n)
        pc = np.asarray(run.particles.particle_of_cell)
        per_cie = CIE_SECONDS * (2.0 if run.model.layout.cell_nodes.shape[1] == 10 else 1.0)
        return per_cie * np.bincount(pc[self.cells[:, 0]], minlength=n).astype(float)

    def summary(self, run, rows: list[dict]) -> dict:
        last = rows[-1]
        return {"n_cie": int(run.sum(self.n_cie)), "l_e_m": self.l_e, "kn_Pa_per_m": self.kn, "alpha": self.alpha,
                "broken_cie": int(last["broken_cie"]), "broken_fraction": last["broken_fraction"],
                "broken_area_m2": last["broken_area_m2"], "Ed_J": last["Ed_J"], "Ef_J": last["Ef_J"],
                "strengths_truncated": self.truncated}

    def cell_fields(self, run) -> dict:
        """The largest damage D of every tet's CIEs (D stays 1 on removed CIEs) and the number of
        its faces that are free contact surface through broken CIEs."""
        c = self.elements
        n = run.model.n_cells
        d = np.asarray(c.damage).max(axis=1) if self.n_cie else np.zeros(0)
        damage = np.zeros(n)
        free = np.zeros(n, dtype=np.int32)
        for side in (0, 1):
            cells = self.cells[:, side]
            np.maximum.at(damage, cells, d)
            np.add.at(free, cells, np.asarray(c.free_face)[:, side].astype(np.int32))
        return {"cie_damage": damage, "broken_faces": free}

    def describe(self) -> str:
        cut = f", {self.truncated} strengths truncated to the snap-back limit" if self.truncated else ""
        n = self.whole.n_cie if self.whole is not None else self.n_cie  # an MPI rank's: the whole model's count
        return f"{n} CIEs (alpha = {self.alpha:g}, l_e = {self.l_e:.3e} m, k_n = {self.kn:.3e} Pa/m{cut})"

    def copy(self) -> "CohesiveModel":
        """The same CIEs with an independent copy of the C++ state (a second run from here)."""
        from dataclasses import replace

        return replace(self, elements=self.elements.copy())

    @property
    def broken(self) -> np.ndarray:
        return np.asarray(self.elements.broken, dtype=bool)


def build_cohesive(X: np.ndarray, cie_nodes: np.ndarray, cie_cells: np.ndarray, material: dict,
                   params: dict, seed: int, l_e: float, draw_index=None, n_draws: int | None = None) -> CohesiveModel:
    """CIEs on the facets ``cie_nodes`` (n, 2, 3|6) of a node layout with reference positions X.

    ``params`` is the config section ``cohesive`` (COHESIVE); ``l_e`` the element
    size of Eq. (4)-(5) (``params['l_e']`` overrides it when > 0). Strengths: f_t lognormal
    (mean ``ft_mean``, coefficient of variation ``ft_cov``, seeded with ``seed``; independent per
    CIE, or a field correlated over ``correlation_length`` when > 0); c from the
    paper's relation c = (f_c/f_t) f_t (1 - sin phi_i) / (2 cos phi_i) per CIE (so it scales
    with f_t) unless ``c`` > 0 sets one value for all; G_IC, G_IIC the same for all CIEs.
    ``draw_index`` (n,): CIE i takes the draw_index[i]-th strength drawn (the CIEs renumbered
    after the draw keep their facets' strengths; the CIEs of some particles of a model take
    those of their places in the whole model); default: the CIEs' own order. ``n_draws``: the
    strengths drawn (the whole model's CIEs; default n).
    """
    if params["l_e"] > 0:
        l_e = params["l_e"]
    kn, ks = penalty_stiffness(material["E"], material["nu"], params["alpha"], l_e)
    n = int(cie_nodes.shape[0])
    if params["correlation_length"] > 0:  # a field at the CIE centroids: independent of the numbering
        from fdem.physics.strength_field import lognormal_field

        centroids = np.asarray(X)[np.asarray(cie_nodes)[:, 0, :3]].mean(axis=1)
        ft = lognormal_field(centroids, params["ft_mean"], params["ft_cov"], params["correlation_length"], seed)
    else:
        ft = sample_strengths(params["ft_mean"], params["ft_cov"], n if n_draws is None else int(n_draws), seed)
        if draw_index is not None:
            ft = np.ascontiguousarray(ft[np.asarray(draw_index, dtype=np.int64)])
    phi_i = math.radians(params["phi_i_deg"])
    ft, c, GIc, GIIc, truncated = fracture_energies(ft, params, kn, ks)
    shared = kernel_params(_kernels.cohesive.Params(), kn=kn, ks=ks, tan_phi_i=math.tan(phi_i),
                           tan_phi_f=math.tan(math.radians(params["phi_f_deg"])), law=MIXED_MODE_LAWS[params["mixed_mode"]],
                           beta=params["beta"], eta=params["eta"])
    inputs = {"cie_nodes": np.ascontiguousarray(cie_nodes, dtype=np.int32), "X": np.ascontiguousarray(X, dtype=np.float64),
              "shared": shared, "ft": np.ascontiguousarray(ft, dtype=float), "c": np.ascontiguousarray(c, dtype=float),
              "GIc": np.broadcast_to(np.asarray(GIc, dtype=float), (n,)).copy(),
              "GIIc": np.broadcast_to(np.asarray(GIIc, dtype=float), (n,)).copy()}
    return CohesiveModel(elements=_elements(inputs), cells=np.ascontiguousarray(cie_cells, dtype=np.int32), l_e=float(l_e),
                         kn=kn, ks=ks, alpha=float(params["alpha"]), ft=np.asarray(ft), c=c, truncated=truncated, inputs=inputs)


def _elements(inputs: dict, keep=None):
    """The C++ CIEs from build_cohesive's inputs (the rows `keep` only, if given)."""
    rows = (lambda a: a) if keep is None else (lambda a: np.ascontiguousarray(a[keep]))
    try:
        return _kernels.cohesive.Elements(rows(inputs["cie_nodes"]), inputs["X"], inputs["shared"], ft=rows(inputs["ft"]),
                                          c=rows(inputs["c"]), GIc=rows(inputs["GIc"]), GIIc=rows(inputs["GIIc"]))
    except ValueError as e:
        hint = ""
        if "snap-back" in str(e):
            sh = inputs["shared"]
            hint = (f"; here k_n = alpha E / l_e = {sh.kn:.3e} Pa/m, k_s = {sh.ks:.3e} Pa/m: raise cohesive.alpha or "
                    "the fracture energies, or lower the strengths")
        raise ConfigError(f"cohesive: {e}{hint}") from None


# A strength truncated to the snap-back limit sits this far below it (relative), so that the
# softening branch keeps a length (delta_f > delta_0 in law.hpp).
SNAP_BACK_MARGIN = 1e-3


def fracture_energies(ft: np.ndarray, params: dict, kn: float, ks: float):
    """(ft, c, GIc, GIIc, truncated) per CIE from the drawn tensile strengths (cohesive.energy_scaling).

    c from the paper's relation c = (f_c/f_t) f_t (1 - sin phi_i)/(2 cos phi_i), or params c > 0
    for all. The law needs 2 G_IC > f_t^2/k_n and 2 G_IIC > c^2/k_s (else delta_f <= delta_0: the
    softening branch would snap back). "hillerborg": G_IC, G_IIC scale with (f_t/ft_mean)^2 and
    (c/c_mean)^2, so every CIE meets the conditions if the mean one does. "none": G the same for
    all, and a strength above the largest that meets both (less SNAP_BACK_MARGIN) is set to it;
    the count is returned (the strength distribution is truncated there).
    """
    phi_i = math.radians(params["phi_i_deg"])
    ratio = params["fc_over_ft"] * (1 - math.sin(phi_i)) / (2 * math.cos(phi_i))  # c / f_t of the relation
    fixed_c = params["c"] > 0
    n = len(ft)
    GIc, GIIc = float(params["GIc"]), float(params["GIIc"])

    def cohesion(f):
        if fixed_c:
            return np.full(len(f), float(params["c"]))
        return np.asarray(_kernels.cohesive.cohesion_from_ft(np.ascontiguousarray(f, dtype=float), phi_i, params["fc_over_ft"]))

    if params["energy_scaling"] == "hillerborg":
        c = cohesion(ft)
        c_mean = float(cohesion(np.array([float(params["ft_mean"])]))[0])
        return ft, c, GIc * (ft / params["ft_mean"]) ** 2, GIIc * (c / c_mean) ** 2, 0
    f_max = math.sqrt(2 * GIc * kn)
    if not fixed_c:
        f_max = min(f_max, math.sqrt(2 * GIIc * ks) / ratio)
    cap = (1 - SNAP_BACK_MARGIN) * f_max
    if n and params["ft_mean"] > cap:  # (no CIEs: nothing to snap back)
        raise ConfigError(f"cohesive: the mean strength ft_mean = {params['ft_mean']:.4g} Pa is above the snap-back limit "
                          f"{f_max:.4g} Pa of G_IC, G_IIC at k_n = {kn:.3e}, k_s = {ks:.3e} Pa/m (the softening branch "
                          "would snap back): raise cohesive.alpha or the fracture energies, or lower the strength")
    over = ft > cap
    if over.any():
        ft = np.where(over, cap, ft)
    return np.ascontiguousarray(ft), cohesion(ft), np.full(n, GIc), np.full(n, GIIc), int(over.sum())
