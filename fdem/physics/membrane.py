"""The rubber membrane of the triaxial test (paper Sect. 4.2: "deformable membrane elements with
Ogden hyperelastic material model that can transmit in-plane force only and has no bending
stiffness") and its contact with the particles. C++: fdem::membrane::Elements (membrane/
elements.hpp, law.hpp) and fdem::membrane::ParticleContact (membrane/contact.hpp); theory,
choices and measured numbers: docs/membrane.md.

    mesh = cylinder_membrane(R, H, z0, edge_length=cfg["edge_length"])      # or mesh_from_config
    model, membrane = attach_membrane(bulk_model, mesh, cfg)                # nodes appended after the particles'
    contact = build_membrane_contact(membrane, particle_surface_triangles(model, particles), model.layout.X, cfg)
    pressure = PressureLoad(membrane.triangles, model.layout.X, p)          # confining pressure, inward
    run = Run(model, [membrane, contact, pressure], ...)

The membrane's nodes belong to no bulk cell: the solver sweeps them apart (solver::ExplicitSolver),
so the bulk is rebuilt on the larger node count (fdem.physics.bulk.with_extra_nodes); its end rings
(``membrane.bottom``, ``membrane.top``, global ids) are clamped to the platens by the caller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fdem import _kernels
from fdem.config.params import Param, Schema, Section, at_least, finite, interval, nonnegative, one_of, positive
from fdem.errors import ConfigError
from fdem.physics.term import Term, kernel_params

_M = _kernels.membrane


def _check_membrane(m: dict, cfg: dict) -> None:
    """Cross-parameter checks, one ConfigError naming the value."""
    if m["law"] == "ogden":
        mu, alpha = m["ogden_mu"], m["ogden_alpha"]
        kept = [(u, a) for u, a in zip(mu, alpha) if u != 0.0]
        if not kept:
            raise ConfigError("membrane.ogden_mu: every mu_p is 0 (no Ogden term left)")
        for u, a in kept:
            if a == 0.0:
                raise ConfigError(f"membrane.ogden_alpha: a term with mu_p = {u:g} Pa has alpha_p = 0 (W has mu_p/alpha_p)")
        mu0 = 0.5 * sum(u * a for u, a in kept)
        if not mu0 > 0.0:
            raise ConfigError(f"membrane: mu0 = 1/2 sum mu_p alpha_p = {mu0:g} Pa must be > 0 (initial shear modulus)")
        if m["tension_field"]:
            for u, a in kept:
                if not u * a > 0.0:
                    raise ConfigError(f"membrane: the tension-field law needs mu_p alpha_p > 0 for every term, got mu_p = {u:g} Pa, "
                                      f"alpha_p = {a:g} (set membrane.tension_field = false or change the term)")
    if m["n_theta"] % 2:
        raise ConfigError(f"membrane.n_theta must be even (alternating diagonals), got {m['n_theta']}")


# The default search buffer of the membrane contact, per skin: a smaller list (fewer couples swept
# at every step) against more searches (a search when a node moved buffer/2).
DEFAULT_BUFFER_PER_SKIN = 0.2

MEMBRANE_CONTACT = Section({
    "friction": Param(0.5, "-", "Coulomb coefficient between the membrane and the particles", nonnegative,
                      "assumption: rubber pressed on rock grips (the compression-shell correction, sources.md [S34], assumes it "
                      "moves with the sample); the paper gives no value"),
    "penalty": Param(100.0, "-", "contact penalty K = penalty x E_m / t0 [Pa/m], E_m = 3 mu0 the rubber's Young's modulus: the "
                     "skin closes fully at a contact pressure of penalty x E_m / 2 (63 MPa by default)", positive,
                     "choice: 1.6 MPa closes 2.5 % of the skin; contact alone dt 1.6e-6 s, with 5 mm rock elements (2.5e-7 s) "
                     "the run's dt drops 1.3 % (docs/membrane.md)"),
    "skin": Param(0.0, "m", "contact distance from the membrane mid-surface; 0 = t0/2 (the rubber's inner face)", nonnegative,
                  "the membrane's half thickness"),
    "buffer": Param(0.0, "m", "search buffer (re-search after a node moved buffer/2); 0 = the skin / 5", nonnegative,
                    "choice: in the breakable demo triaxial, consolidating, the skin / 5 lists 28k couples per rank "
                    "instead of 105k (buffer = the skin) and the membrane contact costs 30 % less (docs/membrane.md)"),
    "kt_ratio": Param(1.0, "-", "tangential spring of a couple / its normal penalty K A", positive,
                      "assumption: the stick displacement at the Coulomb limit is mu times the normal closing"),
    "feature_angle_deg": Param(1.0, "deg", "particle edges whose two faces turn less than this are no edge-edge primitive "
                               "(flat hull facets)", interval(0.0, 180.0, False, True),
                               "choice: a ridge pierces a membrane triangle only when it turns more than ~2 skin / edge_length"),
}, doc="Membrane-particle contact (fdem.physics.membrane): skin penalty on vertex-triangle and edge-edge distances, Coulomb friction.")

MEMBRANE = Section({
    "law": Param("ogden", doc='the rubber: "ogden" (3-term Ogden) or "neo-hookean"', check=one_of("ogden", "neo-hookean"),
                 source="paper Sect. 4.2 (Ogden)"),
    "ogden_mu": Param([0.63e6, 0.0012e6, -0.01e6], "Pa", "Ogden mu_p (a term with mu_p = 0 is left out)", finite,
                      "Ogden 1972's fit to Treloar's data (sources.md [S25], [S26])"),
    "ogden_alpha": Param([1.3, 5.0, -2.0], "-", "Ogden alpha_p", finite, "Ogden 1972's fit to Treloar's data (sources.md [S25], [S26])"),
    "shear_modulus": Param(0.4225e6, "Pa", "neo-Hookean shear modulus mu (law = neo-hookean)", positive,
                           "mu0 = 1/2 sum mu_p alpha_p of the Ogden default"),
    "thickness": Param(2e-3, "m", "reference thickness t0", positive,
                       "assumption for a 300 mm sample: 1 % of D is the usual cap (ASTM D4767, unconfirmed); "
                       "no source gave the rockfill value"),
    "density": Param(930.0, "kg/m^3", "density of the rubber", positive, "natural rubber, specific gravity 0.93 (Thermopedia)"),
    "tension_field": Param(True, doc="relaxed (wrinkling) energy: the membrane carries no compression; false = the plain law"),
    "edge_length": Param(5e-3, "m", "target edge length of the structured membrane mesh", positive,
                         "ours (5 mm: about d_min/2 of the paper's 9-27 mm grains)"),
    "n_theta": Param(0, "-", "columns of the mesh around the axis (even); 0 = from edge_length", at_least(0)),
    "n_z": Param(0, "-", "rows of the mesh along the axis (the two end rows included); 0 = from edge_length", at_least(0)),
    "end_row_height": Param(1e-3, "m", "height of the first and last rows, at the clamped rings (the clamps take the "
                            "pressure and half the radial motion of these rows only); 0 = rows of equal height", nonnegative,
                            "ours: 0.6-1.2 % of the samples' height; thinner rows cut the contact's time step (docs/triaxial.md, "
                            "\"Membrane ends\")"),
    "contact": MEMBRANE_CONTACT,
}, doc="The membrane of the triaxial test, paper Sect. 4.2 (fdem.physics.membrane).", validate=_check_membrane)


def membrane_config(values: dict | None = None) -> dict:
    """The section ``membrane`` with `values` (nested dict, e.g. {"thickness": 1e-3,
    "contact": {"friction": 0.0}}) over the defaults, converted and validated (ConfigError)."""
    from fdem.config import loader

    schema = Schema({"membrane": MEMBRANE})
    cfg = schema.defaults()
    loader.merge(schema, cfg, {"membrane": values or {}})
    loader.validate(schema, cfg)
    return cfg["membrane"]


def law_params(m: dict) -> "_M.Params":
    """The C++ parameters of the membrane law (config section ``membrane``)."""
    p = kernel_params(_M.Params(), thickness=m["thickness"], density=m["density"],
                      compression=_M.Compression.TensionField if m["tension_field"] else _M.Compression.Plain)
    if m["law"] == "ogden":
        kept = [(u, a) for u, a in zip(m["ogden_mu"], m["ogden_alpha"]) if u != 0.0]
        kernel_params(p, law=_M.Law.Ogden, n_terms=len(kept), mu=[u for u, _ in kept], alpha=[a for _, a in kept])
    else:
        kernel_params(p, law=_M.Law.NeoHookean, shear_modulus=m["shear_modulus"])
    try:
        p.validate()
    except ValueError as e:
        raise ConfigError(f"membrane: {e}") from None
    return p


def initial_shear_modulus(m: dict) -> float:
    """mu0 = 1/2 sum mu_p alpha_p (Ogden 1972; = mu for neo-Hookean) [Pa]."""
    return float(law_params(m).initial_shear_modulus)


def contact_penalty(m: dict) -> float:
    """K = membrane.contact.penalty x E_m / t0 [Pa/m], E_m = 3 mu0."""
    return m["contact"]["penalty"] * 3.0 * initial_shear_modulus(m) / m["thickness"]


# Above this confinement number the membrane, which has no bending stiffness and no self-contact,
# has folded through coarse samples (measured at 8.8 and 17; held at 3.5, 4.4 and 6.9:
# docs/triaxial.md, "Membrane thickness").
CONFINEMENT_NUMBER_LIMIT = 8.0


def confinement_number(m: dict, pressure: float, d50: float) -> float:
    """Pi = p d50 / (mu0 t0) [-]: the pressure on a surface void of the grains' size against the
    membrane's in-plane stiffness per unit width (mu0 t0). It sets how far a membrane without
    bending stiffness balloons into the voids between the grains at the wall: a membrane of
    tension T spanning a void of width a sags by ~ p a^2 / (8 T), and T ~ mu0 t0 (lambda - 1)."""
    return pressure * d50 / (initial_shear_modulus(m) * m["thickness"])


def thickness_for_confinement(m: dict, pressure: float, d50: float, limit: float = CONFINEMENT_NUMBER_LIMIT) -> float:
    """The reference thickness t0 [m] that gives the confinement number `limit`."""
    return pressure * d50 / (initial_shear_modulus(m) * limit)


def contact_skin(m: dict) -> float:
    """The skin d^ [m]: membrane.contact.skin, or t0/2."""
    return m["contact"]["skin"] if m["contact"]["skin"] > 0 else 0.5 * m["thickness"]


# --- geometry -----------------------------------------------------------------------------------

@dataclass
class MembraneMesh:
    """A structured membrane cylinder (local node numbering).

    X          (n_theta (n_z + 1), 3) node positions, node (i, j) = j n_theta + i at angle
               2 pi i / n_theta and height z0 + H j / n_z
    triangles  (2 n_theta n_z, 3) int32, outward: (x1 - x0) x (x2 - x0) points away from the axis;
               the quads' diagonals alternate with the column (no handedness: a pressure does not twist it)
    bottom, top (n_theta,) int32 the end rings (j = 0, j = n_z)
    """
    X: np.ndarray
    triangles: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    radius: float
    height: float
    z0: float
    n_theta: int
    n_z: int

    @property
    def n_nodes(self) -> int:
        return int(self.X.shape[0])


def cylinder_membrane(radius: float, height: float, z0: float = 0.0, edge_length: float = 5e-3,
                      n_theta: int = 0, n_z: int = 0, end_row: float = 0.0) -> MembraneMesh:
    """The membrane cylinder of radius R and height H from z0, structured in theta and z:
    n_theta (even) columns and n_z rows, from edge_length unless given (n_theta the even number
    >= 2 pi R / edge_length, n_z >= H / edge_length). With end_row > 0 the first and last rows
    are end_row high and the n_z - 2 others share the rest (n_z >= 2 + (H - 2 end_row) /
    edge_length from edge_length)."""
    for name, v in (("radius", radius), ("height", height), ("edge_length", edge_length)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"membrane mesh: {name} must be positive and finite, got {v}")
    if not math.isfinite(z0):
        raise ConfigError(f"membrane mesh: z0 must be finite, got {z0}")
    if not (math.isfinite(end_row) and 0.0 <= end_row < height / 4):
        raise ConfigError(f"membrane mesh: the end row height must lie in [0, H/4) = [0, {height / 4:.4g}) m, got {end_row}")
    nt = n_theta or 2 * max(3, math.ceil(2 * math.pi * radius / edge_length / 2))
    if end_row > 0.0:
        nz = n_z or 2 + max(1, math.ceil((height - 2 * end_row) / edge_length))
        if nz < 3:
            raise ConfigError(f"membrane mesh: end rows need n_z >= 3, got {nz}")
    else:
        nz = n_z or max(1, math.ceil(height / edge_length))
    if nt < 6 or nt % 2:
        raise ConfigError(f"membrane mesh: n_theta must be even and >= 6, got {nt}")
    if nz < 1:
        raise ConfigError(f"membrane mesh: n_z must be >= 1, got {nz}")
    th = 2 * np.pi * np.arange(nt) / nt
    if end_row > 0.0:
        z = z0 + np.concatenate([[0.0], end_row + (height - 2 * end_row) * np.arange(nz - 1) / (nz - 2), [height]])
    else:
        z = z0 + height * np.arange(nz + 1) / nz
    X = np.stack([np.tile(radius * np.cos(th), nz + 1), np.tile(radius * np.sin(th), nz + 1), np.repeat(z, nt)], axis=1)
    i, j = np.meshgrid(np.arange(nt), np.arange(nz), indexing="xy")
    i, j = i.ravel(), j.ravel()
    a, b = j * nt + i, j * nt + (i + 1) % nt
    c, d = (j + 1) * nt + (i + 1) % nt, (j + 1) * nt + i
    even = (i % 2 == 0)[:, None]
    t1 = np.where(even, np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    t2 = np.where(even, np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    tri = np.stack([t1, t2], axis=1).reshape(-1, 3).astype(np.int32)
    return MembraneMesh(X=X, triangles=np.ascontiguousarray(tri), bottom=np.arange(nt, dtype=np.int32),
                        top=np.arange(nz * nt, (nz + 1) * nt, dtype=np.int32), radius=float(radius), height=float(height),
                        z0=float(z0), n_theta=int(nt), n_z=int(nz))


def mesh_from_config(m: dict, radius: float, height: float, z0: float = 0.0) -> MembraneMesh:
    """cylinder_membrane with the section's edge_length, n_theta, n_z and end_row_height."""
    return cylinder_membrane(radius, height, z0, m["edge_length"], m["n_theta"], m["n_z"], m["end_row_height"])


def surface_triangles(cell_nodes: np.ndarray, X: np.ndarray, cells: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) int32 linear triangles of the local faces `faces` (face f opposite vertex f) of
    `cells`, oriented outward (away from the cell's opposite vertex). 4-node cells: one triangle
    per face; 10-node cells: the 4 sub-triangles of the 6-node face (corner, mid-side nodes)."""
    cells = np.asarray(cells, dtype=np.int64)
    faces = np.asarray(faces, dtype=np.int64)
    cn = np.asarray(cell_nodes)[cells]
    if len(cells) == 0:
        return np.zeros((0, 3), dtype=np.int32)
    keep = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])[faces]  # local vertices of each face
    v = np.take_along_axis(cn[:, :4], keep, axis=1)
    opposite = cn[np.arange(len(cells)), faces]
    n = np.cross(X[v[:, 1]] - X[v[:, 0]], X[v[:, 2]] - X[v[:, 0]])
    inward = np.einsum("ij,ij->i", n, X[opposite] - X[v[:, 0]]) > 0
    keep = np.where(inward[:, None], keep[:, [0, 2, 1]], keep)
    v = np.take_along_axis(cn[:, :4], keep, axis=1)
    if cn.shape[1] == 4:
        return np.ascontiguousarray(v, dtype=np.int32)
    if cn.shape[1] != 10:
        raise ConfigError(f"membrane contact: cells of {cn.shape[1]} nodes (4 or 10 expected)")
    # basix P2 edge nodes: 4 + e for edges [[2,3],[1,3],[1,2],[0,3],[0,2],[0,1]]
    edge = np.full((4, 4), -1)
    for e, (p, q) in enumerate([[2, 3], [1, 3], [1, 2], [0, 3], [0, 2], [0, 1]]):
        edge[p, q] = edge[q, p] = 4 + e

    def mid(a, b):
        return cn[np.arange(len(cells)), edge[keep[:, a], keep[:, b]]]

    m01, m12, m20 = mid(0, 1), mid(1, 2), mid(2, 0)
    out = np.stack([np.stack([v[:, 0], m01, m20], 1), np.stack([m01, v[:, 1], m12], 1), np.stack([m20, m12, v[:, 2]], 1),
                    np.stack([m01, m12, m20], 1)], axis=1).reshape(-1, 3)
    return np.ascontiguousarray(out, dtype=np.int32)


def particle_surface_triangles(model, particles) -> np.ndarray:
    """The exterior faces of the particles of a bulk model as outward linear triangles (the
    particle surface of the contact before any breakage)."""
    from fdem.fem import dolfinx_backend
    from fdem.physics.contact import exterior_faces

    cells, faces = exterior_faces(dolfinx_backend.cell_vertices(particles.mesh), np.asarray(particles.particle_of_cell))
    return surface_triangles(model.layout.cell_nodes, model.layout.X, cells, faces)


def fracture_triangles(model, cohesive) -> np.ndarray:
    """The faces freed by removed CIEs (both sides) as outward linear triangles: append them to
    the exterior faces and pass the result to MembraneContact.set_particle_surface."""
    if cohesive is None or not cohesive.n_cie:
        return np.zeros((0, 3), dtype=np.int32)
    if cohesive.local_facets is None:
        raise ConfigError("membrane contact: the cohesive model has no local facets (build it from the mesh's facet tables)")
    broken = np.flatnonzero(np.asarray(cohesive.elements.broken))
    cells = np.asarray(cohesive.cells)[broken].ravel()
    faces = np.asarray(cohesive.local_facets)[broken].ravel()
    return surface_triangles(model.layout.cell_nodes, model.layout.X, cells, faces)


# --- terms ----------------------------------------------------------------------------------------

@dataclass(eq=False)
class Membrane(Term):
    """The membrane triangles as a force term (C++ fdem::membrane::Elements, live).

    mesh     the MembraneMesh (local numbering); offset: global id of its node 0
    config   the section ``membrane``; mass (n_mesh_nodes,) lumped masses rho t0 A0/3 [kg]
    triangles, bottom, top: global node ids
    """
    mesh: MembraneMesh
    config: dict
    offset: int
    mass: np.ndarray
    kernel: object = None

    name = "membrane"
    shared = True  # MPI ranks: every rank has the whole membrane (its energies booked by rank 0)

    def distribute(self, partition) -> "Membrane":
        """The membrane on MPI ranks: each rank computes the triangles at its share of the
        membrane nodes (contiguous runs of the mesh's node order, rows around the axis), and the
        node forces and energies are shared at every step, those of one process bit for bit
        (membrane::Elements::set_partition, docs/parallel.md)."""
        size = int(partition.comm.Get_size())
        owner = np.full(int(self.kernel.n_nodes), -1, dtype=np.int32)
        k = np.arange(self.mesh.n_nodes, dtype=np.int64)
        owner[self.offset:self.offset + self.mesh.n_nodes] = (k * size) // self.mesh.n_nodes
        self.kernel.set_partition(partition.kernel, owner)
        return self

    @property
    def triangles(self) -> np.ndarray:
        return np.ascontiguousarray(self.mesh.triangles + self.offset, dtype=np.int32)

    @property
    def bottom(self) -> np.ndarray:
        return (self.mesh.bottom + self.offset).astype(np.int32)

    @property
    def top(self) -> np.ndarray:
        return (self.mesh.top + self.offset).astype(np.int32)

    @property
    def nodes(self) -> np.ndarray:
        return np.arange(self.offset, self.offset + self.mesh.n_nodes, dtype=np.int32)

    def ring_force(self, which: str = "top") -> np.ndarray:
        """The membrane's force on the clamped ring ("top" or "bottom") at the last compute [N]:
        the membrane force on its platen, to subtract from the platen force (Henkel and Gilbert's correction, sources.md [S34])."""
        return np.asarray(self.kernel.resultant_force(self.top if which == "top" else self.bottom))

    def columns(self, run, e: dict) -> dict:
        self.kernel.share_output()  # MPI ranks: every rank's triangles (collective; one rank: nothing)
        st = self.kernel.stretch
        return {"Es_membrane_J": self.energy()["stored"], "membrane_stretch_max": float(st[:, 0].max()),
                "membrane_wrinkled": float(np.mean(self.kernel.state == 1)), "membrane_slack": float(np.mean(self.kernel.state == 2)),
                "membrane_top_force_z_N": float(self.ring_force("top")[2])}

    def summary(self, run, rows: list[dict]) -> dict:
        last = rows[-1]
        return {"Es_membrane_J": last["Es_membrane_J"], "membrane_triangles": int(self.kernel.n_triangles),
                "membrane_thickness_m": self.config["thickness"], "membrane_law": self.config["law"],
                "membrane_stretch_max": max(r["membrane_stretch_max"] for r in rows)}

    def describe(self) -> str:
        return (f"membrane {self.config['law']} t0 = {self.config['thickness']:.2e} m, {self.kernel.n_triangles} triangles "
                f"({self.mesh.n_theta} x {self.mesh.n_z})")


def combined_nodes(X_particles: np.ndarray, mass_particles: np.ndarray, X_membrane: np.ndarray, mass_membrane: np.ndarray):
    """(X, mass, offset): the solver's arrays with the membrane nodes appended after the
    particle nodes; offset = the global id of membrane node 0."""
    X = np.ascontiguousarray(np.vstack([np.asarray(X_particles, dtype=float), np.asarray(X_membrane, dtype=float)]))
    mass = np.ascontiguousarray(np.concatenate([np.asarray(mass_particles, dtype=float), np.asarray(mass_membrane, dtype=float)]))
    return X, mass, int(len(X_particles))


def build_membrane(mesh: MembraneMesh, m: dict, X: np.ndarray, offset: int) -> Membrane:
    """The membrane term on the mesh placed at node `offset` of a layout with reference positions
    X (n_nodes, 3) (combined_nodes), config section ``membrane`` (membrane_config)."""
    X = np.ascontiguousarray(X, dtype=float)
    if not np.array_equal(X[offset:offset + mesh.n_nodes], mesh.X):
        raise ConfigError("membrane: the layout's positions at the offset are not the membrane mesh's")
    try:
        kernel = _M.Elements(np.ascontiguousarray(mesh.triangles + offset, dtype=np.int32), X, law_params(m))
    except ValueError as e:
        raise ConfigError(f"membrane: {e}") from None
    mass = np.asarray(kernel.lumped_mass())[offset:offset + mesh.n_nodes].copy()
    return Membrane(mesh=mesh, config=m, offset=offset, kernel=kernel, mass=mass)


def attach_membrane(model, mesh: MembraneMesh, m: dict):
    """(bulk model on the particle nodes + the membrane nodes, Membrane term): the membrane's
    nodes are appended after the particles' (fdem.physics.bulk.with_extra_nodes)."""
    from fdem.physics import bulk as bulk_mod

    offset = int(model.layout.n_nodes)
    membrane = build_membrane(mesh, m, np.vstack([model.layout.X, mesh.X]), offset)
    return bulk_mod.with_extra_nodes(model, mesh.X, membrane.mass), membrane


@dataclass(eq=False)
class MembraneContact(Term):
    """Membrane-particle contact as a force term (C++ fdem::membrane::ParticleContact, live).

    penalty K [Pa/m], skin d^ [m], buffer [m], friction mu; set_particle_surface(tris) replaces
    the particle surface (exterior + fracture faces) from the next step.
    """
    penalty: float
    skin: float
    buffer: float
    friction: float
    kernel: object = None
    own_nodes: np.ndarray | None = None  # MPI ranks: the nodes of this rank's particles (distribute)
    surface: np.ndarray | None = None  # (n, 3) the particle surface given last (before the rank's share is taken)
    exterior: np.ndarray | None = None  # (n, 3) the particles' exterior faces (the first surface)

    name = "membrane_contact"

    def distribute(self, partition) -> "MembraneContact":
        """The membrane against this rank's particles; the forces on the membrane nodes summed
        over the ranks (membrane::ParticleContact::set_partition)."""
        self.own_nodes = partition.owned_nodes
        self.kernel.set_partition(partition.kernel)
        self.set_particle_surface(self.surface)
        return self

    def migrate(self, run, old, new) -> "MembraneContact":
        """After a migration: the surface of this rank's particles now (their exterior faces and
        the faces freed by their removed CIEs, new.cohesive) installed at once, and its couples
        with their friction springs gathered from every rank (membrane::ParticleContact::migrate)."""
        self.own_nodes = new.owned_nodes
        self._install(new.comm.allgather(self.kernel.couple_records()), run.model, new.cohesive, new.owned_nodes)
        return self

    def resplit(self, run) -> None:
        """The surface installed anew and a search at the next step, as after a migration."""
        self._install([self.kernel.couple_records()], run.model, run.cohesive, np.ones(run.model.layout.n_nodes, dtype=bool))

    def _install(self, parts: list, model, cohesive, own_nodes: np.ndarray) -> None:
        """The surface of the particles of own_nodes (exterior and fracture faces) at once, and
        the couples of `parts` (every rank's couple_records) that are theirs."""
        tri = self.exterior if cohesive is None else np.concatenate([self.exterior, fracture_triangles(model, cohesive)])
        self.surface = np.ascontiguousarray(tri, dtype=np.int32).reshape(-1, 3)
        mine = self.surface[own_nodes[self.surface].all(axis=1)]
        try:
            self.kernel.migrate(parts, np.ascontiguousarray(own_nodes, dtype=np.uint8), np.ascontiguousarray(mine, dtype=np.int32))
        except ValueError as e:
            raise ConfigError(f"membrane contact: {e}") from None

    def set_particle_surface(self, triangles: np.ndarray) -> None:
        """The particle surface (exterior and fracture faces of every particle; on MPI ranks this
        rank's are kept), installed at the next compute, with a search."""
        self.surface = np.ascontiguousarray(triangles, dtype=np.int32).reshape(-1, 3)
        if self.own_nodes is not None:  # this rank's particles' faces only
            triangles = np.asarray(triangles).reshape(-1, 3)
            triangles = triangles[self.own_nodes[triangles].all(axis=1)]
        try:
            self.kernel.set_particle_surface(np.ascontiguousarray(triangles, dtype=np.int32))
        except ValueError as e:
            raise ConfigError(f"membrane contact: {e}") from None

    def columns(self, run, e: dict) -> dict:
        te = self.energy()
        st = self.kernel.stats()
        # an MPI rank's share (its particles' couples), summed over the ranks
        stored, friction, work, touching, crossed = run.sum(np.array(
            [te["stored"], te["friction"], te["work"], self.kernel.touching, st["crossed"]], dtype=float))
        return {"Es_membrane_contact_J": float(stored), "Ef_membrane_contact_J": float(friction),
                "W_membrane_surface_J": float(work), "membrane_contact_touching": int(touching),
                "membrane_contact_gap_min_m": run.min(min(st["min_distance"], self.skin)), "membrane_contact_crossed": int(crossed)}

    def summary(self, run, rows: list[dict]) -> dict:
        st = self.kernel.stats()
        last = rows[-1]
        return {"membrane_contact_penalty_Pa_per_m": self.penalty, "membrane_contact_skin_m": self.skin,
                "membrane_contact_friction": self.friction, "Es_membrane_contact_J": last["Es_membrane_contact_J"],
                "Ef_membrane_contact_J": last["Ef_membrane_contact_J"],
                "membrane_contact_gap_min_m": min(r["membrane_contact_gap_min_m"] for r in rows),
                "membrane_contact_crossed_max": max(r["membrane_contact_crossed"] for r in rows),
                "membrane_contact_searches": st["searches"], "membrane_contact_degenerate": st["degenerate"]}

    def describe(self) -> str:
        st = self.kernel.stats()
        return (f"membrane contact K = {self.penalty:.3e} Pa/m, skin {self.skin:.2e} m, mu {self.friction:g}, "
                f"{st['particle_triangles']} particle triangles")


def build_membrane_contact(membrane: Membrane, particle_triangles: np.ndarray, X: np.ndarray, m: dict | None = None) -> MembraneContact:
    """The contact of the membrane with the particle surface triangles (global ids, outward) on a
    layout with reference positions X; parameters from the section ``membrane`` (default: the
    membrane's own)."""
    m = m if m is not None else membrane.config
    c = m["contact"]
    K, skin = contact_penalty(m), contact_skin(m)
    buffer = c["buffer"] if c["buffer"] > 0 else DEFAULT_BUFFER_PER_SKIN * skin
    params = kernel_params(_M.ContactParams(), penalty=K, skin=skin, buffer=buffer, friction=c["friction"], kt_ratio=c["kt_ratio"],
                           feature_angle=math.radians(c["feature_angle_deg"]))
    try:
        kernel = _M.ParticleContact(membrane.triangles, np.ascontiguousarray(X, dtype=float), params,
                                    np.ascontiguousarray(particle_triangles, dtype=np.int32))
    except ValueError as e:
        raise ConfigError(f"membrane contact: {e}") from None
    tri = np.ascontiguousarray(particle_triangles, dtype=np.int32)
    return MembraneContact(kernel=kernel, penalty=K, skin=skin, buffer=buffer, friction=c["friction"], surface=tri, exterior=tri)
