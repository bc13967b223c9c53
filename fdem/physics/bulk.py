"""The bulk of the particles (paper Eq. 1, F_e): the node layout (broken or continuous), the
lumped masses, the finite-strain tets with their material (C++ fdem::bulk::Elements), the
element bound of the stable time step; and the breakable model with the cohesive interface
elements of breakable particles (fdem.physics.cohesive).

mesh (fdem.geometry.meshing) -> layout, mass, facets (fdem.fem.dolfinx_backend) -> BulkModel
(+ CohesiveModel) -> the solver (fdem.run.driver)

Layouts: "continuous" (dolfinx's Lagrange space: unbreakable particles), "broken" (DG: every tet
owns its nodes, a CIE on every interior facet of every particle), and mixed: the broken layout
with the node pairs of the facets that carry no CIE merged back into one node (unbreakable
particles of a breakable run, see build_breakable_model). Mixed layouts share nodes between
tets, so the solver takes its gathered (not fused) path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fdem import _kernels
from fdem.config.params import Param, Section, interval, one_of, positive
from fdem.errors import ConfigError
from fdem.fem import dolfinx_backend, reference_element
from fdem.geometry.meshing import ParticleMesh
from fdem.physics.term import Term

# Table 1 of the paper is lost in our copy: the elastic constants come from a later paper of
# the same group (docs/sources.md).
MATERIAL = Section({
    "law": Param("neo-hookean", doc="hyperelastic law: compressible neo-Hookean or St Venant-Kirchhoff (svk); both reduce to "
                 "the paper's linear elasticity at small strain", check=one_of("neo-hookean", "svk"),
                 source="our choice: finite strain, fragments rotate freely"),
    "E": Param(40e9, "Pa", "Young's modulus of the grains", positive, "docs/sources.md [S1] (later paper of the group)"),
    "nu": Param(0.2, "-", "Poisson's ratio", interval(-1.0, 0.5, True, True), "docs/sources.md [S1]"),
    "rho": Param(2700.0, "kg/m^3", "density", positive, "docs/sources.md [S1]"),
}, doc="The grain material (fdem.physics.bulk).")

LAWS = {"neo-hookean": _kernels.bulk.Law.NeoHookean, "svk": _kernels.bulk.Law.StVenantKirchhoff}


def lame(E: float, nu: float) -> tuple[float, float]:
    """(mu, lambda) from Young's modulus and Poisson's ratio."""
    return E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))


def dilatational_wave_speed(E: float, nu: float, rho: float) -> float:
    """c_d = sqrt(E (1 - nu) / (rho (1 + nu) (1 - 2 nu)))."""
    return math.sqrt(E * (1 - nu) / (rho * (1 + nu) * (1 - 2 * nu)))


def critical_step(omega2: float, xi: float) -> float:
    """Critical step of central differences for the squared highest frequency omega2, reduced
    for bulk viscosity of damping ratio xi: 2/omega (sqrt(1 + xi^2) - xi)."""
    return 2.0 / math.sqrt(omega2) * (math.sqrt(1 + xi * xi) - xi)


# Cost of one P1 tet per step: its forces and the update of its nodes (the broken layout), measured
# with `fdem bench-ranks` on the demo triaxial (docs/parallel.md, "Balance"); a ten-node tet is
# taken as 10/4 of it (not measured).
CELL_SECONDS = 1.7e-7


def own_cells(run) -> np.ndarray:
    """(n_cells,) bool: the cells this MPI rank advances (all of them in one process)."""
    part = run.partition
    return np.ones(run.model.n_cells, dtype=bool) if part is None else part.cell_owner == part.rank


@dataclass(eq=False)
class BulkModel(Term):
    """The bulk: layout, masses, the C++ tets (``bulk``, one block) and their stable-step bound.
    As a term it installs nothing (the solver is built on its blocks) and reports the particles."""
    particles: ParticleMesh
    layout: dolfinx_backend.NodeLayout
    mass: np.ndarray  # (n_nodes,) lumped nodal mass [kg]
    element_mass: np.ndarray  # (n_cells, nodes_per_cell): each element's own lumped masses
    bulk: _kernels.bulk.Elements
    material: dict
    omega2_elements: np.ndarray  # (n_cells,) largest eigenvalue of M_e^-1 K_e [1/s^2]
    bulk_viscosity: float  # b1
    # where its particles sit in the whole sample's numbering (fdem.parallel.blocks), when
    # build_breakable_model could tell (a mesh numbered particle by particle); else None
    numbering: object = None

    @property
    def n_cells(self) -> int:
        return self.bulk.n_cells

    name = "bulk"

    @property
    def blocks(self) -> list:
        """The bulk blocks of the solver (one material each)."""
        return [self.bulk]

    def omega2(self, mass=None) -> float:
        """The largest eigenvalue of M_e^-1 K_e over the elements: by Irons' theorem an upper
        bound of the assembled bulk's omega_max^2."""
        return float(self.omega2_elements.max())

    def cell_fields(self, run) -> dict:
        return {"particle": self.particles.ids[self.particles.particle_of_cell].astype(np.int32)}  # the sample's numbers

    def describe(self) -> str:
        return f"{self.n_cells} tets (P{self.layout.degree}), {self.layout.n_nodes} nodes"

    def particle_work(self, run) -> np.ndarray:
        pc = np.asarray(run.particles.particle_of_cell)
        per_cell = CELL_SECONDS * self.layout.cell_nodes.shape[1] / 4.0
        return per_cell * np.bincount(pc[own_cells(run)], minlength=int(run.particles.n_particles)).astype(float)

    def stable_time_step(self, *terms, **named) -> float:
        """Critical step of central differences (critical_step) from the bounds: omega_max^2 <= the bulk's
        element bound + the bounds of the other terms (Weyl's inequality for M^-1 sum_k K_k):
        the CIE springs (cohesive::Elements::omega2_bound), the contact penalty of every face
        that is or may become contact surface (contact::Driver::omega2_bound), ...
        ``terms`` (or named: cohesive=..., contact=...) may contain None (absent physics)."""
        w2 = float(self.omega2_elements.max())
        for t in (*terms, *named.values()):
            if t is not None:
                w2 += t.omega2(self.mass)
        return critical_step(w2, self.bulk_viscosity)

    def element_length(self) -> np.ndarray:
        """Characteristic length per element, L_e = 2 c_d / omega_e (the element size that its
        highest frequency corresponds to; equals the altitude-like size h for P1)."""
        m = self.material
        return 2.0 * dilatational_wave_speed(m["E"], m["nu"], m["rho"]) / np.sqrt(self.omega2_elements)


def _node_layout(particles: ParticleMesh, degree: int, broken: bool) -> dolfinx_backend.NodeLayout:
    try:
        return dolfinx_backend.node_layout(particles.mesh, degree, broken=broken)
    except ValueError as e:
        raise ConfigError(f"mesh: {e}") from None


def build_bulk_model(particles: ParticleMesh, degree: int, material: dict, broken: bool = True,
                     bulk_viscosity: float = 0.0) -> BulkModel:
    """Node layout, lumped mass and C++ bulk elements on a particle mesh."""
    layout = _node_layout(particles, degree, broken)
    mass = dolfinx_backend.lumped_mass(layout, material["rho"])
    if broken:
        element_mass = mass[layout.cell_nodes]
    else:  # an element's own lumped masses are those of the broken layout of the same degree
        dg = _node_layout(particles, degree, True)
        element_mass = dolfinx_backend.lumped_mass(dg, material["rho"])[dg.cell_nodes]
    return _bulk_on_layout(particles, layout, mass, element_mass, material, bulk_viscosity)


def _block(layout, cell_nodes: np.ndarray, material: dict):
    """A C++ bulk block of the tets cell_nodes on all the layout's nodes, with the material."""
    dphi, w = reference_element.basis_gradients(layout.degree)
    try:
        blk = _kernels.bulk.Elements(np.ascontiguousarray(cell_nodes), layout.X, dphi, w)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    mu, lam = lame(material["E"], material["nu"])
    blk.set_material(LAWS[material["law"]], np.full(blk.n_cells, mu), np.full(blk.n_cells, lam))
    return blk


def _viscosity(model: BulkModel) -> np.ndarray:
    """Per-cell coefficient of the linear bulk viscosity: b1 rho c_d L_e."""
    m = model.material
    return model.bulk_viscosity * m["rho"] * dilatational_wave_speed(m["E"], m["nu"], m["rho"]) * model.element_length()


def _bulk_on_layout(particles, layout, mass, element_mass, material, bulk_viscosity, numbering=None) -> BulkModel:
    bulk = _block(layout, layout.cell_nodes, material)
    omega2 = bulk.element_omega2(np.ascontiguousarray(element_mass))
    model = BulkModel(particles, layout, mass, element_mass, bulk, material, omega2, bulk_viscosity, numbering)
    if bulk_viscosity > 0:
        bulk.set_viscosity(_viscosity(model))
    return model


def with_extra_nodes(model: BulkModel, X_extra: np.ndarray, mass_extra: np.ndarray) -> BulkModel:
    """The bulk model on its nodes followed by extra nodes of no bulk cell (the membrane of the
    triaxial test): the layout's X and n_nodes and the mass array are extended and the C++ bulk
    block is rebuilt on the larger node count (same cells, material, element bound, viscosity).
    The solver sweeps the extra nodes apart (solver::ExplicitSolver). The layout keeps the space
    ``V`` it came from (its dofs cover the particle nodes only: use it for its mesh)."""
    X_extra, mass_extra = _check_extra(X_extra, mass_extra)
    lay = model.layout
    layout = dolfinx_backend.NodeLayout(V=lay.V, degree=lay.degree, broken=lay.broken, X=np.ascontiguousarray(np.vstack([lay.X, X_extra])),
                                        cell_nodes=lay.cell_nodes, n_nodes=int(lay.n_nodes + len(X_extra)))
    mass = np.concatenate([model.mass, mass_extra])
    return _bulk_on_layout(model.particles, layout, mass, model.element_mass, model.material, model.bulk_viscosity, model.numbering)


def _check_extra(X_extra, mass_extra):
    X_extra = np.asarray(X_extra, dtype=float).reshape(-1, 3)
    mass_extra = np.asarray(mass_extra, dtype=float).reshape(-1)
    if len(mass_extra) != len(X_extra):
        raise ConfigError(f"extra nodes: {len(X_extra)} positions but {len(mass_extra)} masses")
    if not (np.all(np.isfinite(X_extra)) and np.all(np.isfinite(mass_extra)) and np.all(mass_extra > 0)):
        raise ConfigError("extra nodes: positions must be finite and masses positive")
    return X_extra, mass_extra


def merge_node_pairs(layout: dolfinx_backend.NodeLayout, pairs: np.ndarray):
    """Identify the node pairs (m, 2) of a layout (coincident nodes of two tets): returns the
    merged layout and the map old node -> new node. New nodes are numbered in the order of
    their lowest old node, so the result does not depend on the order of the pairs. The merged
    layout keeps the DG space ``V`` it came from (its dofs no longer match the node numbers:
    use it for its mesh only) and has broken = False."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = layout.n_nodes
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    # renumber components by their lowest node (connected_components already visits nodes in
    # increasing order, so its labels are increasing in the lowest node; made explicit here)
    first = np.full(label.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, label, np.arange(n))
    rank = np.empty_like(first)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    new = rank[label].astype(np.int32)
    X = np.zeros((len(first), 3))
    X[new] = layout.X
    merged = dolfinx_backend.NodeLayout(V=layout.V, degree=layout.degree, broken=False, X=X,
                                        cell_nodes=np.ascontiguousarray(new[layout.cell_nodes]),
                                        n_nodes=int(len(first)))
    return merged, new


def build_breakable_model(particles: ParticleMesh, degree: int, material: dict, cohesive_params: dict,
                          seed: int = 0, bulk_viscosity: float = 0.0, keep=None, extra_nodes=None, gather=None):
    """Bulk elements and CIEs: a CIE on every interior facet of every breakable particle
    (``cohesive_params['breakable']``, see fdem.physics.cohesive.breakable_particles); the facets of
    unbreakable particles are merged back (continuous space inside those particles). ``keep``
    (optional callable tables -> bool mask over the interior facets) drops further facets from
    the CIEs, which are then merged too (e.g. a column with CIEs on chosen planes only).

    Returns (BulkModel, CohesiveModel). l_e of Eq. (4)-(5) is the mean element size of the
    breakable particles' tets (ParticleBlocks.mean_element_size) unless cohesive.l_e > 0.
    ``extra_nodes`` = (X (k, 3), mass (k,)): nodes of no bulk cell appended after the particles'
    (the membrane of the triaxial test), in the layout of the bulk and of the CIEs alike.
    ``cohesive.numbering``: the CIEs sorted by their cells ("cell": the solver's gather then reads nearby force slots, 1.6x faster
    per CIE at 100k P1 tets: docs/performance.md, "Cohesive interface elements") or in dolfinx's facet order ("facet"). Either way each
    facet gets the strength it is drawn in facet order: the two differ in the order of the sums.

    ``particles`` may hold some of a sample's particles (Sample.mesh(ids=...): an MPI rank's own).
    ``gather`` (callable (ids, ParticleBlocks of this model's particles) -> the whole sample's
    ParticleBlocks, e.g. ParticleBlocks.gather over the ranks) then tells it the rest: its l_e
    and its CIEs' strengths are those of the whole sample's model, and model.numbering places it
    in the whole model's numbering (fdem.parallel.blocks). Without it the mesh must be the whole
    sample.
    """
    from fdem.parallel.blocks import LocalNumbering, ParticleBlocks, ParticleShare, edge_length_sums, node_boxes, particle_counts
    from fdem.physics import cohesive as cohesive_mod

    ids = particles.ids
    if gather is None and not particles.is_whole:
        raise ConfigError(f"build_breakable_model: the mesh holds {particles.n_particles} of the sample's {particles.n_whole} "
                          "particles; pass gather= to place them in the whole model")
    dg = _node_layout(particles, degree, True)
    tables = dolfinx_backend.facet_tables(particles.mesh, dg, particles.particle_of_cell)
    breakable_whole = cohesive_mod.breakable_particles(cohesive_params["breakable"], particles.n_whole)
    breakable = breakable_whole[ids]
    on = breakable[tables.cie_particle]
    if keep is not None:
        on = on & np.asarray(keep(tables), dtype=bool)
    mass_dg = dolfinx_backend.lumped_mass(dg, material["rho"])
    element_mass = mass_dg[dg.cell_nodes]
    if on.all():
        layout, new, mass = dg, np.arange(dg.n_nodes, dtype=np.int32), mass_dg
    else:
        pairs = np.stack([tables.cie_nodes[~on, 0].ravel(), tables.cie_nodes[~on, 1].ravel()], axis=1)
        layout, new = merge_node_pairs(dg, pairs)
        mass = np.bincount(new, weights=mass_dg, minlength=layout.n_nodes)
    idx = np.flatnonzero(on)  # the CIEs' facets, in facet order
    edge_sum = edge_length_sums(layout.X, layout.cell_nodes, particles.particle_of_cell, particles.n_particles)
    try:
        counts = particle_counts(particles.particle_of_cell, layout.cell_nodes, tables.cie_particle[idx], tables.ext_particle,
                                 particles.n_particles)
    except ValueError as e:
        if gather is not None:
            raise ConfigError(f"build_breakable_model: {e}: its particles cannot be placed in the whole model") from None
        counts = None  # a mesh not numbered particle by particle (a file's conformal particles): one process only
    cells = np.bincount(particles.particle_of_cell, minlength=particles.n_particles)
    part = ParticleBlocks(np.column_stack([cells, np.zeros((len(cells), 3), dtype=np.int64)]) if counts is None else counts, edge_sum,
                          node_boxes(layout.X, layout.cell_nodes, particles.particle_of_cell, particles.n_particles))
    whole = part if gather is None else gather(ids, part)
    share = gather if isinstance(gather, ParticleShare) else None
    numbering = None if counts is None else LocalNumbering(ids, whole, share)
    if extra_nodes is not None:
        X_extra, mass_extra = _check_extra(*extra_nodes)
        layout = dolfinx_backend.NodeLayout(V=layout.V, degree=layout.degree, broken=layout.broken,
                                            X=np.ascontiguousarray(np.vstack([layout.X, X_extra])), cell_nodes=layout.cell_nodes,
                                            n_nodes=int(layout.n_nodes + len(X_extra)))
        mass = np.concatenate([mass, mass_extra])
    bulk_model = _bulk_on_layout(particles, layout, mass, element_mass, material, bulk_viscosity, numbering)
    try:
        l_e = whole.mean_element_size(breakable_whole)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    # each CIE takes the strength drawn for its facet's place among the whole model's CIE
    # facets in facet order, whatever the numbering and whichever ranks hold the particles
    draw = np.arange(len(idx)) if numbering is None else numbering.global_indices("cies")
    perm = np.arange(len(idx))
    if cohesive_params["numbering"] == "cell":
        perm = np.lexsort((tables.cie_cells[idx, 1], tables.cie_cells[idx, 0]))
    elif cohesive_params["numbering"] != "facet":
        raise ConfigError(f"cohesive.numbering must be 'facet' or 'cell', got {cohesive_params['numbering']!r}")
    idx = idx[perm]
    cie = cohesive_mod.build_cohesive(layout.X, new[tables.cie_nodes[idx]], tables.cie_cells[idx], material,
                                      cohesive_params, seed, l_e, draw_index=draw[perm], n_draws=len(idx) if numbering is None else whole.total("cies"))
    cie.local_facets = np.ascontiguousarray(tables.cie_local_facet[idx])
    return bulk_model, cie


def make_solver(model: BulkModel, dt: float, cohesive=None, contact=None, extra=(), cells=None):
    """The explicit solver on a bulk model with the force terms given (Terms or None), installed
    in the order cohesive, contact, extra. The terms are live: the solver advances their own
    state (copy a term's kernel for an independent second run). cells (n_cells,) bool: the
    bulk of these cells only (an MPI rank's, fdem.parallel), on all the nodes."""
    blocks = model.blocks if cells is None else [block_of_cells(model, cells)]
    solver = _kernels.solver.ExplicitSolver(blocks, model.mass, model.layout.X)
    solver.dt = dt
    for t in (cohesive, contact, *extra):
        if t is not None and t.kernel is not None:
            solver.add_term(t.kernel)
    return solver


def block_of_cells(model: BulkModel, cells: np.ndarray):
    """A C++ bulk block of some cells of the model (mask), on all its nodes: the same tets, law,
    material and viscosity as the model's block has for them."""
    cells = np.asarray(cells, dtype=bool)
    blk = _block(model.layout, model.layout.cell_nodes[cells], model.material)
    if model.bulk_viscosity > 0:
        blk.set_viscosity(np.ascontiguousarray(_viscosity(model)[cells]))
    return blk


def nodes_of_cells(model: BulkModel, cells: np.ndarray | None = None) -> np.ndarray:
    """(n_nodes,) bool: the nodes of the cells `cells` (mask; None: of every cell)."""
    lay = model.layout
    out = np.zeros(lay.n_nodes, dtype=bool)
    out[(lay.cell_nodes if cells is None else lay.cell_nodes[np.asarray(cells, dtype=bool)]).ravel()] = True
    return out


def node_ownership(model: BulkModel, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(own, shared) node masks of an MPI rank whose cells are `cells` (mask): the nodes of its
    cells, and the nodes of no cell (a membrane: every rank advances it alike)."""
    return nodes_of_cells(model, cells), ~nodes_of_cells(model)


def with_mass_scaling(model: BulkModel, omega2_cap: float) -> tuple[BulkModel, float]:
    """Selective mass scaling: every element whose bound omega_e^2 exceeds ``omega2_cap`` gets
    its own lumped masses multiplied by omega_e^2 / omega2_cap, so that no element bound is above
    the cap (omega^2 scales as 1/m) and, by Irons' theorem, neither is the assembled bulk's. The
    nodal masses gain the added element masses (any layout: continuous, broken or mixed; nodes
    of no cell keep theirs). For quasi-static runs (the packing, the triaxial test): the few
    sliver elements of a hull mesh no longer set the step (with CIEs and contact too: their
    frequencies at a sliver's nodes fall with its mass). Returns the model and the added mass as a
    fraction of the total."""
    if not omega2_cap > 0:
        raise ConfigError(f"mass scaling: the cap of omega^2 must be positive, got {omega2_cap}")
    factor = np.maximum(1.0, model.omega2_elements / omega2_cap)
    element_mass = model.element_mass * factor[:, None]
    mass = model.mass.copy()
    np.add.at(mass, model.layout.cell_nodes, element_mass - model.element_mass)
    added = float(mass.sum() - model.mass.sum()) / float(model.mass.sum())
    return (_bulk_on_layout(model.particles, model.layout, mass, element_mass, model.material, model.bulk_viscosity, model.numbering),
            added)


def with_mass_scaling_above(model: BulkModel, quantile: float) -> tuple[BulkModel, float]:
    """with_mass_scaling with the cap at this quantile of the element bounds (the experiments'
    ``mass_scaling_quantile``); quantile >= 1 leaves the model as it is (added mass 0)."""
    if quantile >= 1:
        return model, 0.0
    num = model.numbering
    if num is None or num.share is None:
        return with_mass_scaling(model, float(np.quantile(model.omega2_elements, quantile)))
    # a model of some particles: the quantile of the whole model's bounds, each cell's from the
    # rank that owns its particle (a quantile does not depend on their order)
    pc = np.asarray(model.particles.particle_of_cell)
    cap = float(np.quantile(num.gather_own(model.omega2_elements, pc), quantile))
    scaled, _ = with_mass_scaling(model, cap)
    added = num.gather_own((scaled.element_mass - model.element_mass).sum(axis=1), pc)
    total = num.gather_own(model.element_mass.sum(axis=1), pc)
    total = np.append(total, model.mass[~nodes_of_cells(model)])  # nodes of no cell (a membrane: every rank's)
    return scaled, math.fsum(added) / math.fsum(total)
