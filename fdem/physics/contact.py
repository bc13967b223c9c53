"""Contact between particles and fragments (paper Sect. 2.1): Munjiza's potential-function
contact between the tets with a free face (exterior, or a face of a removed CIE), Coulomb
friction per couple; the rigid platens of fdem.physics.platens act through the same driver.
C++: fdem::contact::Driver (contact/driver.hpp and the headers it combines); theory, choices and
measured numbers: docs/contact.md.

model (layout, masses) + particles + CIEs + config sections ``contact`` and ``platens`` ->
ContactModel (a force term; its platens are ContactModel.platens, a term of their own)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fdem import _kernels
from fdem.config.params import Param, Section, nonnegative, positive
from fdem.errors import ConfigError, InternalError
from fdem.fem import dolfinx_backend
from fdem.physics import platens as platens_mod
from fdem.physics.term import Term, kernel_params

BROKEN_INTERFACE_DEFAULT = "tan(phi_f)"


def _check_contact(c: dict, cfg: dict) -> None:
    if cfg.get("platens") and not c["enabled"]:
        raise ConfigError("platens are defined but contact.enabled = false: rigid platens act through the contact; "
                          "set contact.enabled = true")


FRICTION = Section({
    "particle_particle": Param(0.577, "-", "Coulomb coefficient between free faces of two particles", nonnegative,
                               "docs/sources.md [S1] (later paper of the group)"),
    "particle_platen": Param(0.1, "-", "Coulomb coefficient between a particle and a rigid platen", nonnegative,
                             "paper Sect. 3"),
    "broken_interface": Param(BROKEN_INTERFACE_DEFAULT, "-", "Coulomb coefficient between the two faces of a removed CIE "
                              '(fracture faces); "tan(phi_f)" = tan(cohesive.phi_f_deg), Eq. (7)\'s residual friction',
                              nonnegative, "paper Eq. (7)", also=(BROKEN_INTERFACE_DEFAULT,)),
}, doc="Coulomb coefficients per pair type.")

CONTACT = Section({
    "enabled": Param(False, doc="contact between particles and fragments and with the platens"),
    "eps_p": Param(0.0, "Pa", "penalty of the potential; 0 = material.E (face to face the penetration is ~p/(8 eps_p) of h)",
                   nonnegative, "docs/contact.md Sect. 6 (measured compromise of stiffness and time step)"),
    "kt_ratio": Param(0.25, "-", "tangential penalty of a couple / its normal face stiffness 8 eps_p A / h", positive,
                      "assumption (docs/contact.md)"),
    "buffer": Param(0.0, "m", "search buffer; 0 = 0.2 x mean edge of the contact elements (sub-tets for 10-node tets)",
                    nonnegative, "docs/contact.md"),
    "friction": FRICTION,
}, doc="Contact, paper Sect. 2.1 (fdem.physics.contact); the platens are a table of their own.", validate=_check_contact)


def default_eps_p(material: dict) -> float:
    """eps_p = 0 in the config: E. Face to face the contact pressure is ~8 eps_p delta/h, so a
    grain loaded to 100 MPa penetrates ~3e-4 h, far below the force maximum of the potential at
    delta ~ 0.15 h (docs/contact-potential.md Sect. 7); a platen on a vertex of a faceted
    sphere is much softer (the penetrated volume grows like delta^3), and 0.1 E made it carry
    most of the strain energy (docs/contact.md)."""
    return 1.0 * material["E"]


def friction_coefficients(friction_cfg: dict, phi_f_deg: float) -> dict:
    """The coefficients per pair type; the fracture faces' follows phi_f unless set (Eq. 7)."""
    out = dict(friction_cfg)
    if out["broken_interface"] == BROKEN_INTERFACE_DEFAULT:
        out["broken_interface"] = math.tan(math.radians(phi_f_deg))
    return out


def exterior_faces(vertices: np.ndarray, particle_of_cell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cells, local faces) of the faces that are exterior to their particle: faces of one cell
    only, or shared by cells of two particles (once per side). Local face f is opposite local
    vertex f. vertices (n_cells, 4) from dolfinx_backend.cell_vertices."""
    n = len(vertices)
    faces = np.stack([np.delete(vertices, f, axis=1) for f in range(4)], axis=1)  # (n, 4, 3)
    keys = np.sort(faces.reshape(-1, 3), axis=1)
    order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))
    ks = keys[order]
    same = np.all(ks[1:] == ks[:-1], axis=1)
    interior = np.zeros(4 * n, dtype=bool)
    a, b = order[:-1][same], order[1:][same]
    joined = particle_of_cell[a // 4] == particle_of_cell[b // 4]
    interior[a[joined]] = True
    interior[b[joined]] = True
    ext = np.flatnonzero(~interior)
    return (ext // 4).astype(np.int32), (ext % 4).astype(np.int32)


# Cost per step of a tet-tet candidate pair in the narrow phase: every listed pair (the pre-tests),
# one that reaches the exact intersection, and on top one that touches (the overlap's integrals
# and friction): two cells of one particle (fracture faces, pressed face to face) or of two
# particles. Measured with `fdem bench-ranks` on the demo triaxial: the exact test at its
# installation (nothing touching), the touching couples fitted to 8 ranks' narrow phases late in
# its breakable shearing (docs/parallel.md, "Balance").
PAIR_SECONDS = 1.0e-8
EXACT_SECONDS = 7.5e-7
TOUCH_ONE_PARTICLE_SECONDS = 3.4e-6
TOUCH_TWO_PARTICLES_SECONDS = 4.0e-7


def couple_particles(driver, particle_of_cell: np.ndarray, n_cells: int) -> np.ndarray:
    """(n_pairs, 2) the particle of each element of the driver's tet-tet couples (elements of
    10-node cells are their 8 sub-tets); a model of its own particles' ghost elements: -1."""
    pairs = np.asarray(driver.pairs())
    per_cell = driver.n_elements // max(n_cells, 1)
    out = np.full(pairs.shape, -1, dtype=np.int64)
    real = pairs < driver.n_elements
    out[real] = np.asarray(particle_of_cell)[pairs[real] // per_cell]
    return out


@dataclass(eq=False)
class ContactModel(Term):
    """The contact of a run, a force term.

    driver     fdem._kernels.contact.Driver: the C++ term, live (the solver advances it)
    eps_p      penalty of the potential [Pa]; kt_ratio; buffer [m] of the search
    friction   the Coulomb coefficients per pair type
    platens    the rigid platens (fdem.physics.platens.Platens, a term of their own)
    """
    driver: object
    eps_p: float
    kt_ratio: float
    buffer: float
    friction: dict
    platens: "platens_mod.Platens | None" = None

    name = "contact"

    @property
    def kernel(self):
        return self.driver

    def omega2(self, mass: np.ndarray) -> float:
        """Bound of the squared frequency added by the contact springs (contact::Driver::
        omega2_bound); add it to the bulk's and the CIEs' for the time step."""
        return float(self.driver.omega2_bound(np.ascontiguousarray(mass)))

    def columns(self, run, e: dict) -> dict:
        st = self.driver.stats()
        te = self.energy()
        # an MPI rank's share, summed over the ranks (the platens' work is booked by rank 0)
        stored, friction, work, pairs, touching, entry = run.sum(np.array(
            [te["stored"], te["friction"], te["work"], st["pairs"] + st["platen_pairs"], st["touching"] + st["touching_platen"],
             st["entry_energy"]], dtype=float))
        return {"Ef_J": e["Ef"], "Es_contact_J": float(stored), "Ef_contact_J": float(friction), "W_platens_J": float(work),
                "contact_pairs": int(pairs), "contact_touching": int(touching), "contact_entry_energy_J": float(entry)}

    def distribute(self, partition) -> "ContactModel":
        """Told the partition: this rank computes the couples with an element of its own
        particles, on ghost copies of the others near them (contact::Driver::set_partition)."""
        coh = partition.cohesive
        cie_global = coh.global_index if coh is not None and coh.global_index is not None else np.zeros(0, dtype=np.int32)
        # the ranks name the nodes and elements they exchange by the whole model's numbers
        # (docs/parallel.md, "Distributing the memory")
        nodes, _ = partition.node_numbers(self.driver.n_nodes)
        self.driver.set_global_numbers(nodes.astype(np.int32), element_numbers(self.driver, partition))
        self.driver.set_partition(partition.kernel, partition.local_owner, np.ascontiguousarray(cie_global, dtype=np.int32),
                                  cie_places(partition))
        if partition.numbering is not None:  # a model of some particles: the others' elements come as ghost copies
            self.driver.set_ghost_elements(True)
        if coh is not None and coh.n_cie:
            self.driver.attach_cohesive(coh.elements)
        return self

    def migrate(self, run, old, new) -> "ContactModel":
        """After a migration: the driver told the new ranks of the particles and this rank's CIEs
        (new.cohesive, migrated before), and its couples with their friction springs gathered from
        every rank (contact::Driver::repartition, merge_couples); the next step searches."""
        parts = new.comm.allgather(self.driver.couple_records())
        coh = new.cohesive
        cie_global = coh.global_index if coh is not None and coh.global_index is not None else np.zeros(0, dtype=np.int32)
        self.driver.repartition(new.local_owner, np.ascontiguousarray(cie_global, dtype=np.int32), cie_places(new))
        self.driver.merge_couples(parts)
        if coh is not None and coh.n_cie:
            self.driver.attach_cohesive(coh.elements)
        return self

    def particle_work(self, run) -> np.ndarray:
        """The tet-tet couples this rank computes, by what their last update cost (the driver's
        pair_work_flags), half to the particle of each element it owns: a couple within a rank
        counts once, and one across two ranks, computed by both, half on each."""
        from fdem.errors import ConfigError

        part = run.partition
        if part is not None and part.numbering is not None:
            raise ConfigError("contact: the work of models of some particles is not estimated (they do not migrate)")
        n = int(run.particles.n_particles)
        particle = couple_particles(self.driver, run.particles.particle_of_cell, run.model.n_cells)
        flags = np.asarray(self.driver.pair_work_flags())
        touch = np.where(particle[:, 0] == particle[:, 1], TOUCH_ONE_PARTICLE_SECONDS, TOUCH_TWO_PARTICLES_SECONDS)
        cost = PAIR_SECONDS + EXACT_SECONDS * (flags & 1) + touch * ((flags >> 1) & 1)
        out = np.zeros(n)
        for side in (0, 1):
            p = particle[:, side]
            mine = np.ones(len(p), dtype=bool) if part is None else part.local_owner[p] == part.rank
            out += np.bincount(p[mine], weights=0.5 * cost[mine], minlength=n)
        return out

    def resplit(self, run) -> None:
        """A search at the next step, as after a migration (its couples merged with themselves)."""
        self.driver.merge_couples([self.driver.couple_records()])

    def summary(self, run, rows: list[dict]) -> dict:
        st = self.driver.stats()
        last = rows[-1]
        return {"eps_p_Pa": self.eps_p, "contact_buffer_m": self.buffer, "contact_kt_ratio": self.kt_ratio,
                "Ef_J": last["Ef_J"], "Es_contact_J": last["Es_contact_J"], "Ef_contact_J": last["Ef_contact_J"],
                "W_platens_J": last["W_platens_J"], "contact_searches": st["searches"], "contact_degenerate": st["degenerate"],
                "contact_time_s": st["t_update"]}

    def copy(self, cohesive=None) -> "ContactModel":
        """An independent copy of the C++ state (with its platens), attached to `cohesive` (a
        CohesiveModel, e.g. its copy) if given."""
        from dataclasses import replace

        driver = self.driver.copy()
        if cohesive is not None and cohesive.n_cie:
            driver.attach_cohesive(cohesive.elements)
        out = replace(self, driver=driver)
        if self.platens is not None:
            out.platens = replace(self.platens, driver=driver, items=list(self.platens.items))
        return out

    def describe(self) -> str:
        names = ", ".join(p.name for p in self.platens.items) if self.platens and self.platens.items else "none"
        return (f"{self.driver.n_active} contact elements (eps_p = {self.eps_p:.3e} Pa, buffer = {self.buffer:.3e} m), "
                f"platens: {names}")


def cie_places(partition) -> np.ndarray:
    """(n_cie,) int32: the place of every CIE of the rank's model among its owner rank's own
    CIEs (in their order: by particle, increasing), where the owner's flags of it arrive at a
    search. A model of some of the particles counts the others' CIEs from the whole model's
    blocks."""
    owner = partition.cell_owner[partition.cie_cells[:, 0]] if len(partition.cie_cells) else np.zeros(0, dtype=np.int32)
    num = partition.numbering
    if num is None:  # the whole model: the rank of each CIE among its owner's
        order = np.argsort(owner, kind="stable")
        first = np.searchsorted(owner[order], np.arange(partition.size))
        place = np.empty(len(owner), dtype=np.int32)
        place[order] = np.arange(len(owner)) - first[owner[order]]
        return place
    cies = num.whole.counts[:, 2]
    before = np.zeros(len(cies), dtype=np.int64)  # per particle: its owner's CIEs of lower particles
    for r in range(partition.size):
        mine = partition.owner == r
        before[mine] = np.concatenate([[0], np.cumsum(cies[mine])[:-1]])
    local_first = np.concatenate([[0], np.cumsum(cies[num.ids])[:-1]])  # the model's first CIE of each of its particles
    lp = np.repeat(np.arange(len(num.ids)), cies[num.ids])  # the model's particle of each of its CIEs
    if len(lp) != len(owner):
        raise InternalError(f"contact: the model has {len(owner)} CIEs, its particles' blocks {len(lp)}")
    return (before[num.ids[lp]] + np.arange(len(lp)) - local_first[lp]).astype(np.int32)


def element_numbers(driver, partition) -> np.ndarray:
    """(n_elements,) int32: the whole model's number of each contact element of the rank's
    model (element = cell, or 8 cell + k for the sub-tets of 10-node cells)."""
    n = driver.n_elements
    if partition.numbering is None:
        return np.arange(n, dtype=np.int32)
    cells = partition.numbering.global_indices("cells")
    per_cell = n // max(len(cells), 1)
    if per_cell * len(cells) != n:
        raise InternalError(f"contact: {n} elements on {len(cells)} cells")
    return (per_cell * np.repeat(cells, per_cell) + np.tile(np.arange(per_cell), len(cells))).astype(np.int32)


def build_contact(bulk_model, particles, contact_cfg: dict, platens_cfg: dict | None = None, cohesive=None,
                  phi_f_deg: float = 30.0) -> ContactModel:
    """The contact driver on a bulk model (any layout: continuous, broken or mixed) with the
    CIEs of a CohesiveModel (their removal frees faces), from the config sections ``contact``
    and ``platens`` (CONTACT, fdem.physics.platens.PLATEN); phi_f_deg = cohesive.phi_f_deg (the
    default friction of the fracture faces)."""
    layout = bulk_model.layout
    material = bulk_model.material
    vertices = dolfinx_backend.cell_vertices(particles.mesh)
    cn = layout.cell_nodes
    # the first 4 nodes of a cell sit at its vertices: copies of one vertex coincide
    X = layout.X
    first = np.full(int(vertices.max()) + 1, -1, dtype=np.int64)
    first[vertices.ravel()[::-1]] = cn[:, :4].ravel()[::-1]
    gap = np.abs(X[cn[:, :4]] - X[first[vertices]]).max()
    if gap > 1e-9 * max(np.ptp(X, axis=0).max(), 1e-300):
        raise RuntimeError("contact: the node layout's vertex nodes do not match the mesh's cell vertices")
    pc = np.asarray(particles.particle_of_cell)
    ext_cells, ext_faces = exterior_faces(vertices, pc)
    has_cie = cohesive is not None and cohesive.n_cie
    cie_cells = np.ascontiguousarray(cohesive.cells, dtype=np.int32) if has_cie else np.zeros((0, 2), dtype=np.int32)
    eps_p = contact_cfg["eps_p"] if contact_cfg["eps_p"] > 0 else default_eps_p(material)
    numbering = getattr(bulk_model, "numbering", None)  # a model that may hold some of the particles
    if numbering is not None:  # the whole model's mean corner edge, the same on every rank
        edge = numbering.whole.mean_element_size()
    else:
        i, j = np.triu_indices(4, 1)
        edge = float(np.linalg.norm(X[cn[:, i]] - X[cn[:, j]], axis=2).mean())
    if layout.degree == 2:
        edge *= 0.5  # the sub-tets
    buffer = contact_cfg["buffer"] if contact_cfg["buffer"] > 0 else 0.2 * edge
    fr = friction_coefficients(contact_cfg["friction"], phi_f_deg)
    mu = kernel_params(_kernels.contact.FrictionCoefficients(), **fr)
    params = kernel_params(_kernels.contact.Params(), eps_p=eps_p, kt_ratio=contact_cfg["kt_ratio"], buffer=buffer, mu=mu)
    try:
        driver = _kernels.contact.Driver(np.ascontiguousarray(X), np.ascontiguousarray(cn), vertices, pc.astype(np.int32),
                                         ext_cells, ext_faces, cie_cells, params)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if has_cie:
        driver.attach_cohesive(cohesive.elements)
    model = ContactModel(driver=driver, eps_p=eps_p, kt_ratio=contact_cfg["kt_ratio"], buffer=buffer, friction=fr)
    extent = h_mean = None
    if numbering is not None:  # the whole model's box and mean face height (docs/parallel.md)
        extent = numbering.extent(X)
        h_mean, h_min = face_heights(driver, pc, 1 if layout.degree == 1 else 8, numbering)
        if h_min > 0:
            driver.set_min_face_height(h_min)  # the stable step's stiffness model and bound use it
    model.platens = platens_mod.build_platens(driver, X, eps_p, platens_cfg or {}, extent=extent, h_mean=h_mean)
    return model


def face_heights(driver, particle_of_cell: np.ndarray, per_cell: int, numbering) -> tuple[float, float]:
    """The whole model's mean and least height 3V/A of the faces that are or may become contact
    surface (contact::Driver::mean_face_height, min_face_height) from a model of some of its
    particles: per particle a correctly rounded sum and a min, gathered from the particles'
    owners [m] (0, 0 without such faces)."""
    from fdem.parallel.blocks import per_particle

    elems, heights = driver.face_heights()
    n = len(numbering.ids)
    p = np.asarray(particle_of_cell)[elems // per_cell]
    sums = per_particle(heights, p, n, math.fsum)
    mins = per_particle(heights, p, n, lambda h: min(h, default=math.inf))
    counts = np.bincount(p, minlength=n)
    sums, mins, counts = numbering.per_particle(sums), numbering.per_particle(mins), numbering.per_particle(counts)
    total = int(counts.sum())
    return (math.fsum(sums) / total, float(mins.min())) if total else (0.0, 0.0)
