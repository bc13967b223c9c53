"""Particle meshes from gmsh: generated spheres and boxes, or a user's .msh file.

Every particle is one gmsh volume (one physical volume group) meshed with tetrahedra of target
size ``h`` (m) and geometry order 1 (4-node) or 2 (10-node, curved boundary). Only the gmsh API
is used here; the gmsh model is handed to :mod:`fdem.fem.dolfinx_backend` to build the dolfinx mesh.

gmsh is run quiet, single-threaded and with fixed algorithms (2D Frontal-Delaunay, 3D Delaunay)
so the same call gives the same mesh. If the caller already has a gmsh session open, it is left
as found (own temporary model, options restored); otherwise gmsh is initialized and finalized.
"""
from __future__ import annotations

import contextlib
import math
import os
import uuid
import warnings
from dataclasses import dataclass, field

import numpy as np

from fdem.geometry import rigid
from fdem.geometry.boundary_caps import Removed, peel_boundary_caps

from fdem.config.params import Param, Section, one_of, positive
from fdem.errors import ConfigError
from fdem.fem import dolfinx_backend as backend


def _check_mesh(m: dict, cfg: dict) -> None:
    if m["shape"] == "file" and not m["file"]:
        raise ConfigError("mesh.file must name a .msh file when mesh.shape = 'file'")
    if not all(v > 0 for v in m["lengths"]):
        raise ConfigError(f"mesh.lengths must be positive, got {m['lengths']}")


MESH = Section({
    "shape": Param("sphere", doc="particle geometry: a generated sphere or box, or a gmsh .msh file (each volume a particle)",
                   check=one_of("sphere", "box", "file"), source="paper Sect. 3 (a sphere)"),
    "diameter": Param(0.06, "m", "sphere diameter", positive, "paper Sect. 3: 60 mm grain"),
    "lengths": Param([0.1, 0.02, 0.02], "m", "box edge lengths", None, "chosen (a small test specimen)"),
    "h": Param(0.01, "m", "target element size (gmsh edge length)", positive, 'paper Sect. 3: "approximately 10 mm"'),
    "order": Param(2, doc="element order: 1 (4-node) or 2 (10-node tets)", check=one_of(1, 2),
                   source='paper Sect. 3: "quadratic tetrahedral elements"'),
    "file": Param("", doc="gmsh .msh file (4- or 10-node tets; one particle per volume or physical group), or a .geo script meshed with its own options (meshes/), when shape = \"file\""),
    "layout": Param("continuous", doc="node layout: continuous (unbreakable particles) or broken (every tet owns its nodes: CIEs)",
                    check=one_of("continuous", "broken"), source="docs/theory.md Sect. 1: the broken (DG) space carries the CIEs"),
}, doc="The particle mesh (fdem.geometry.meshing): generated with gmsh or read from a file.", validate=_check_mesh)


def build_particles(mesh_cfg: dict) -> "ParticleMesh":
    """The particle mesh of a config section ``mesh``."""
    shape, h, order = mesh_cfg["shape"], mesh_cfg["h"], mesh_cfg["order"]
    try:
        if shape == "sphere":
            return generate_sphere(mesh_cfg["diameter"], h, order=order)
        if shape == "box":
            return generate_box(mesh_cfg["lengths"], h, order=order)
        return read_msh(mesh_cfg["file"])
    except ValueError as e:  # the mesh generators and reader name the problem
        raise ConfigError(f"mesh: {e}") from None

# gmsh element type ids (MSH format): 4-node and 10-node tetrahedra.
_GMSH_TET = {4: 1, 11: 2}


@dataclass
class ParticleMesh:
    """A tetrahedral mesh of one or more particles.

    mesh              dolfinx Mesh on MPI.COMM_SELF
    particle_of_cell  (n_cells,) int32, particle id 0..n_particles-1 of every cell, in dolfinx's
                      local cell order
    n_particles       number of particles
    geometry_order    1 (straight 4-node tets) or 2 (curved 10-node tets)
    physical_tags     (n_particles,) int32, gmsh physical-group tag of each particle
    caps_removed, caps_volume  boundary caps peeled off hull meshes (generate_polyhedra) and
                      their volume [m^3]
    particle_ids      (n_particles,) int64: the sample's number of each particle, when the mesh
                      holds some of a sample's particles (Sample.mesh(ids=...)); None: 0..n-1
    sample_particles  the particles of that sample (0: the mesh holds them all)
    """
    mesh: object
    particle_of_cell: np.ndarray
    n_particles: int
    geometry_order: int
    physical_tags: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    caps_removed: int = 0
    caps_volume: float = 0.0
    particle_ids: np.ndarray | None = None
    sample_particles: int = 0

    @property
    def n_cells(self) -> int:
        return int(self.particle_of_cell.shape[0])

    @property
    def ids(self) -> np.ndarray:
        """The sample's number of each particle of the mesh."""
        return np.arange(self.n_particles, dtype=np.int64) if self.particle_ids is None else self.particle_ids

    @property
    def n_whole(self) -> int:
        """The particles of the whole sample (this mesh may hold some of them)."""
        return self.sample_particles or self.n_particles

    @property
    def is_whole(self) -> bool:
        return self.n_whole == self.n_particles


# ---------------------------------------------------------------------------------------------
# gmsh session handling
# ---------------------------------------------------------------------------------------------

@contextlib.contextmanager
def _stderr_silenced():
    """gmsh prints its 'not initialized' errors from C++ straight to fd 2."""
    try:
        fd = os.dup(2)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(fd, 2)
        os.close(fd)


def _gmsh_initialized(gmsh) -> bool:
    if hasattr(gmsh, "isInitialized"):                  # gmsh >= 4.9
        return bool(gmsh.isInitialized())
    with _stderr_silenced():                            # gmsh 4.8 (Debian 12): probe
        try:
            return gmsh.option.getString("General.Version") != ""
        except Exception:                               # raised after a finalize()
            return False


def _options(h: float | None) -> dict:
    opts = {"General.Terminal": 0, "General.NumThreads": 1,
            "Mesh.Algorithm": 6, "Mesh.Algorithm3D": 1}
    if h is not None:
        opts.update({"Mesh.MeshSizeMin": h, "Mesh.MeshSizeMax": h,
                     "Mesh.MeshSizeFromCurvature": 0})
    return opts


# gmsh's optimizer reworks the tets of quality (gamma) below this threshold (gmsh's default:
# 0.3). Hull meshes get 0.7: their slivers set the stable step of breakable assemblies (bulk,
# CIEs and the contact model of the thinnest element). Measured on the demo sample at h = 8 mm:
# the worst element's step x 1.9 and the triaxial run's step 2.60e-9 -> 6.15e-9 s (x 2.36), 5 %
# fewer tets, deterministic, meshing time unchanged (docs/performance.md).
HULL_OPTIMIZE_THRESHOLD = 0.7

# With generate_polyhedra(..., cap_ratio > 0) the boundary caps (fdem.geometry.boundary_caps)
# thinner than cap_ratio times their longest edge are peeled off the hull meshes, while each
# particle loses at most HULL_CAP_VOLUME of its volume: slivers on nearly flat hull edges that the
# optimizer cannot reach, which set the stable step (the triaxial specimen: specimen.cap_ratio).
HULL_CAP_VOLUME = 5e-3


@contextlib.contextmanager
def _gmsh_model(h: float | None = None, extra: dict | None = None):
    """Yield the gmsh module with a fresh current model and fdem's options set (plus ``extra``)."""
    import gmsh     # imported here: importing gmsh resets the SIGINT handler
    own = not _gmsh_initialized(gmsh)
    saved, previous = {}, None
    if own:
        gmsh.initialize(readConfigFiles=False)          # no user gmshrc: reproducible
    else:
        previous = gmsh.model.getCurrent()
    try:
        for name, value in {**_options(h), **(extra or {})}.items():
            if not own:
                saved[name] = gmsh.option.getNumber(name)
            gmsh.option.setNumber(name, value)
        gmsh.model.add(f"fdem-{uuid.uuid4().hex[:8]}")
        yield gmsh
    finally:
        if own:
            gmsh.finalize()
        else:
            gmsh.model.remove()
            for name, value in saved.items():
                gmsh.option.setNumber(name, value)
            if previous:
                gmsh.model.setCurrent(previous)


# ---------------------------------------------------------------------------------------------
# input checks and the common finish
# ---------------------------------------------------------------------------------------------

def _check_h_order(h, order):
    if not (isinstance(h, (int, float, np.floating, np.integer)) and math.isfinite(h) and h > 0):
        raise ValueError(f"element size h must be a finite number > 0 (m), got {h!r}")
    if order not in (1, 2):
        raise ValueError(f"geometry order must be 1 or 2, got {order!r}")


def _vec3(name, v, positive=False):
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    if positive and np.any(a <= 0):
        raise ValueError(f"{name} must be > 0, got {v!r}")
    return a


def _mesh_and_order(gmsh, h, order):
    try:
        gmsh.model.mesh.generate(3)
        if order == 2:
            gmsh.model.mesh.setOrder(2)
    except Exception as err:        # gmsh raises bare Exceptions, e.g. h far too large
        raise ValueError(f"gmsh could not mesh the particles with h = {h} m, order {order}: "
                         f"{err}") from None
    return _to_particle_mesh(gmsh)


def _to_particle_mesh(gmsh) -> ParticleMesh:
    mesh, tags = backend.mesh_from_gmsh_model(gmsh.model)
    if tags.size == 0:
        raise ValueError("the mesh has no tetrahedra")
    dmin, dmax = backend.cell_jacobian_extrema(mesh)
    bad = ~(dmin * dmax > 0)
    if bad.any():
        raise ValueError(f"{np.count_nonzero(bad)} of {tags.size} cells are inverted or "
                         "degenerate (det J changes sign or vanishes inside the cell); "
                         "remesh (finer h, or geometry order 1)")
    physical, particle = np.unique(tags, return_inverse=True)
    return ParticleMesh(mesh=mesh, particle_of_cell=particle.astype(np.int32),
                        n_particles=int(physical.size),
                        geometry_order=backend.geometry_order(mesh),
                        physical_tags=physical.astype(np.int32))


# ---------------------------------------------------------------------------------------------
# generators
# ---------------------------------------------------------------------------------------------

def generate_sphere(diameter: float, h: float, order: int = 2,
                    center=(0.0, 0.0, 0.0)) -> ParticleMesh:
    """One spherical particle of ``diameter`` (m), element size ``h`` (m), geometry ``order``."""
    _check_h_order(h, order)
    if not (math.isfinite(diameter) and diameter > 0):
        raise ValueError(f"diameter must be a finite number > 0 (m), got {diameter!r}")
    c = _vec3("center", center)
    with _gmsh_model(h) as gmsh:
        vol = gmsh.model.occ.addSphere(*c, 0.5 * diameter)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(3, [vol], 1)
        return _mesh_and_order(gmsh, h, order)


def generate_box(lengths, h: float, order: int = 1, origin=(0.0, 0.0, 0.0)) -> ParticleMesh:
    """One box particle spanning [origin, origin + lengths] (m)."""
    return generate_boxes([(origin, lengths)], h, order)


def generate_boxes(boxes, h: float, order: int = 1) -> ParticleMesh:
    """Several box particles, ``boxes`` = [(origin, lengths), ...]; particle i is box i.

    Boxes may touch but not overlap. They stay separate gmsh volumes (no fragment/fusion), so
    touching boxes get independent, generally non-matching surface meshes and share no node.
    """
    _check_h_order(h, order)
    if len(boxes) == 0:
        raise ValueError("boxes is empty")
    lo, hi = [], []
    for i, box in enumerate(boxes):
        try:
            origin, lengths = box
        except (TypeError, ValueError):
            raise ValueError(f"box {i} must be (origin, lengths), got {box!r}") from None
        o = _vec3(f"box {i} origin", origin)
        lo.append(o)
        hi.append(o + _vec3(f"box {i} lengths", lengths, positive=True))
    lo, hi = np.array(lo), np.array(hi)
    for i in range(len(boxes)):
        for j in range(i):
            gap = np.minimum(hi[i], hi[j]) - np.maximum(lo[i], lo[j])
            if np.all(gap > 1e-12 * np.max(hi - lo)):
                raise ValueError(f"boxes {j} and {i} overlap")
    with _gmsh_model(h) as gmsh:
        vols = [gmsh.model.occ.addBox(*lo[i], *(hi[i] - lo[i])) for i in range(len(boxes))]
        gmsh.model.occ.synchronize()
        for i, vol in enumerate(vols):
            gmsh.model.addPhysicalGroup(3, [vol], i + 1)
        return _mesh_and_order(gmsh, h, order)


# ---------------------------------------------------------------------------------------------
# user meshes
# ---------------------------------------------------------------------------------------------

def read_msh(path) -> ParticleMesh:
    """Read a gmsh .msh file of 4-node or 10-node tetrahedra; particles are gmsh volumes. A
    gmsh .geo script (e.g. meshes/sphere.geo) is meshed first, with the options it sets (3D,
    then to Mesh.ElementOrder).

    With physical volume groups, each group is one particle (volumes in no group are dropped
    with a warning, as gmsh itself does when saving); without, each meshed volume entity is one
    particle. Physical groups of lower dimension are ignored. Particle i has the i-th smallest
    tag (``ParticleMesh.physical_tags``).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"mesh file not found: {path}")
    with _gmsh_model() as gmsh:
        try:
            gmsh.merge(path)
            if path.endswith(".geo"):
                order = int(gmsh.option.getNumber("Mesh.ElementOrder"))
                gmsh.model.mesh.generate(3)
                if order == 2:
                    gmsh.model.mesh.setOrder(2)
        except Exception as err:
            raise ValueError(f"gmsh could not read {path}: {err}") from None
        meshed = {}                                      # volume tag -> element type
        for _, tag in gmsh.model.getEntities(3):
            types = list(gmsh.model.mesh.getElementTypes(3, tag))
            if not types:
                continue
            bad = [t for t in types if t not in _GMSH_TET]
            if bad:
                names = sorted({gmsh.model.mesh.getElementProperties(t)[0] for t in bad})
                raise ValueError(f"{path}: volume {tag} has non-tetrahedral or unsupported "
                                 f"elements {names}; fdem needs 4- or 10-node tetrahedra")
            if len(types) > 1:
                raise ValueError(f"{path}: volume {tag} mixes 4- and 10-node tetrahedra")
            meshed[tag] = types[0]
        if not meshed:
            raise ValueError(f"{path}: no 3D tetrahedral elements (a surface mesh only?)")
        if len(set(meshed.values())) > 1:
            raise ValueError(f"{path}: mixes 4-node and 10-node tetrahedra")

        # Rebuild the physical groups: 3D only, only meshed volumes, each volume in one group.
        groups = {}
        for _, ptag in gmsh.model.getPhysicalGroups(3):
            groups[ptag] = [int(v) for v in gmsh.model.getEntitiesForPhysicalGroup(3, ptag)
                            if int(v) in meshed]
            if not groups[ptag]:
                raise ValueError(f"{path}: physical volume group {ptag} has no tetrahedra")
        if groups:
            owner = {}
            for ptag, vols in groups.items():
                for v in vols:
                    if v in owner:
                        raise ValueError(f"{path}: volume {v} is in physical groups "
                                         f"{owner[v]} and {ptag}; a cell must be in one particle")
                    owner[v] = ptag
            dropped = sorted(set(meshed) - set(owner))
            if dropped:
                warnings.warn(f"{path}: volumes {dropped} are in no physical group: ignored")
        else:
            groups = {v: [v] for v in sorted(meshed)}
        gmsh.model.removePhysicalGroups()
        for ptag, vols in groups.items():
            gmsh.model.addPhysicalGroup(3, vols, ptag)
        # dolfinx's gmsh reader needs node tags 1..N without gaps.
        gmsh.model.mesh.renumberNodes()
        gmsh.model.mesh.renumberElements()
        return _to_particle_mesh(gmsh)


# ---------------------------------------------------------------------------------------------
# meshes from arrays, transforms
# ---------------------------------------------------------------------------------------------

def from_arrays(points, cells, particle_of_cell=None) -> ParticleMesh:
    """A 4-node tet mesh from arrays: points (n, 3) [m], cells (m, 4) (positively or negatively
    oriented), particle_of_cell (m,) particle ids 0..k-1 (default: one particle). Cells of
    different particles should not share points (they would be one body in a continuous
    layout). Used for hand-made contact set-ups and the contact benchmark's loose particles."""
    pts = np.asarray(points, dtype=np.float64)
    cl = np.asarray(cells, dtype=np.int64)
    if pts.ndim != 2 or pts.shape[1] != 3 or cl.ndim != 2 or cl.shape[1] != 4 or len(cl) == 0:
        raise ValueError("from_arrays needs points (n, 3) and cells (m, 4), m > 0")
    if cl.min() < 0 or cl.max() >= len(pts):
        raise ValueError("cells refer to points that do not exist")
    pc = np.zeros(len(cl), dtype=np.int64) if particle_of_cell is None else np.asarray(particle_of_cell, dtype=np.int64)
    if pc.shape != (len(cl),) or pc.min() < 0:
        raise ValueError("particle_of_cell needs one non-negative id per cell")
    v = np.einsum("ij,ij->i", pts[cl[:, 1]] - pts[cl[:, 0]],
                  np.cross(pts[cl[:, 2]] - pts[cl[:, 0]], pts[cl[:, 3]] - pts[cl[:, 0]]))
    if np.any(np.abs(v) <= 1e-12 * np.abs(pts).max() ** 3):
        raise ValueError("from_arrays: a cell is flat")
    cl = cl.copy()
    neg = v < 0
    cl[neg, 2], cl[neg, 3] = cl[neg, 3].copy(), cl[neg, 2].copy()
    mesh, original = backend.mesh_from_arrays(pts, cl)
    ids, particle = np.unique(pc[original], return_inverse=True)
    return ParticleMesh(mesh=mesh, particle_of_cell=particle.astype(np.int32), n_particles=int(ids.size),
                        geometry_order=1, physical_tags=ids.astype(np.int32))


def transformed(particles: ParticleMesh, matrix, shift=(0.0, 0.0, 0.0)) -> ParticleMesh:
    """The particles moved by x -> matrix x + shift (in place; returns the same object). Use a
    rotation for a tilted specimen (e.g. a block on an inclined platen)."""
    A = np.asarray(matrix, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(A)) or not np.linalg.det(A) > 1e-12:
        raise ValueError("transformed: the matrix must be finite with a positive determinant (a reflection would invert the cells)")
    backend.transform_geometry(particles.mesh, A, shift)
    return particles


# ---------------------------------------------------------------------------------------------
# convex polyhedra (fdem.geometry.polyhedra hulls, placed by a packing)
# ---------------------------------------------------------------------------------------------

_TET_TYPE = {order: etype for etype, order in _GMSH_TET.items()}    # geometry order -> gmsh type

def _polyhedra_input(hulls, placements, h, order, h_relative):
    from fdem.errors import ConfigError
    from fdem.geometry.polyhedra import Hull

    hulls = list(hulls)
    if not hulls or not all(isinstance(x, Hull) for x in hulls):
        raise ConfigError("hulls must be a non-empty list of fdem.geometry.polyhedra.Hull")
    if placements is None:
        placements = [(np.eye(3), np.zeros(3))] * len(hulls)
    placements = list(placements)
    if len(placements) != len(hulls):
        raise ConfigError(f"placements must give one (R, t) per hull: {len(placements)} for "
                          f"{len(hulls)} hulls")
    checked = []
    for i, pl in enumerate(placements):
        try:
            R, t = (np.asarray(a, dtype=np.float64) for a in pl)
        except (TypeError, ValueError):
            raise ConfigError(f"placements[{i}] must be (R, t), got {pl!r}") from None
        if (R.shape != (3, 3) or t.shape != (3,) or not np.all(np.isfinite(R))
                or not np.all(np.isfinite(t)) or np.abs(R @ R.T - np.eye(3)).max() > 1e-9
                or np.linalg.det(R) < 0):
            raise ConfigError(f"placements[{i}] must be a proper rotation R (3, 3) and a "
                              "translation t (3,), finite")
        checked.append((R, t))
    if not (isinstance(h, (int, float, np.floating, np.integer)) and math.isfinite(h) and h > 0):
        raise ConfigError(f"h (element size) must be a finite number > 0 "
                          f"({'times d_eq' if h_relative else 'm'}), got {h!r}")
    if order not in (1, 2):
        raise ConfigError(f"order (geometry order) must be 1 or 2, got {order!r}")
    return hulls, checked


# gmsh's 10-node tetrahedron (MSH format): nodes 4..9 on the edges (0,1), (1,2), (0,2), (0,3),
# (2,3), (1,3) of the corner nodes 0..3
_GMSH_TET10_EDGES = np.array([[0, 1], [1, 2], [0, 2], [0, 3], [2, 3], [1, 3]])


def _mesh_hull(gmsh, hull, size, order, cap_ratio=0.0):
    """Mesh ``hull`` in its body frame in the current (empty) gmsh model with the geo kernel:
    one point per vertex (element size ``size``), one line per edge shared by its two
    triangles, one plane surface per triangle, a surface loop and a volume; then, if cap_ratio >
    0, its thin boundary caps are peeled off. Returns the node coordinates (n, 3), the tets
    (m, 4 or 10) as 0-based node indices in gmsh node order, and the caps removed."""
    geo = gmsh.model.geo
    pts = [geo.addPoint(*p, meshSize=size) for p in hull.vertices]
    lines = {}
    surfaces = []
    for tri in hull.triangles:
        loop = []
        for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            key = (min(a, b), max(a, b))
            if key not in lines:
                lines[key] = geo.addLine(pts[key[0]], pts[key[1]])
            loop.append(lines[key] if a == key[0] else -lines[key])
        surfaces.append(geo.addPlaneSurface([geo.addCurveLoop(loop)]))
    geo.addVolume([geo.addSurfaceLoop(surfaces)])
    geo.synchronize()
    try:
        gmsh.model.mesh.generate(3)
        if order == 2:
            gmsh.model.mesh.setOrder(2)
    except Exception as err:        # gmsh raises bare Exceptions
        raise ValueError(f"gmsh could not mesh a hull (d_eq = {hull.d_eq} m) with h = {size} m, "
                         f"order {order}: {err}") from None
    _, nodes = gmsh.model.mesh.getElementsByType(_TET_TYPE[order])
    tags, coords, _ = gmsh.model.mesh.getNodes()
    if nodes.size == 0:
        raise ValueError(f"gmsh made no tetrahedra for a hull (d_eq = {hull.d_eq} m), h = {size} m")
    order_of = np.argsort(tags)
    index = order_of[np.searchsorted(tags, nodes, sorter=order_of)]
    X, cells = coords.reshape(-1, 3), index.reshape(-1, 4 if order == 1 else 10)
    if order == 2:
        # the faces are flat, so the edge nodes are the edges' midpoints: placed here exactly.
        # gmsh's are off by ~1e-14 m, and differently after another mesh in the same process
        # (a P2 mesh after a P1 one: 2 nodes of the tiny sample moved by 1.7e-18 m); a subset
        # of the particles must mesh bitwise as in the whole sample (fdem.parallel.blocks)
        X = X.copy()
        X[cells[:, 4:]] = 0.5 * (X[cells[:, _GMSH_TET10_EDGES[:, 0]]] + X[cells[:, _GMSH_TET10_EDGES[:, 1]]])
    if cap_ratio <= 0:
        return X, cells, Removed(0, 0.0)
    return peel_boundary_caps(X, cells, cap_ratio, HULL_CAP_VOLUME)


def generate_polyhedra(hulls, placements, h: float, order: int = 1, h_relative: bool = False,
                       msh_path=None, cap_ratio: float = 0.0) -> ParticleMesh:
    """Mesh every placed convex hull as its own body; particle i is ``hulls[i]``.

    hulls       list of fdem.geometry.polyhedra.Hull (body frame)
    placements  [(R, t), ...] one per hull, x = R X + t (e.g. ``Packing.placements``), or
                None: the hulls where they are (body frame)
    h           target element size: in m, or, with ``h_relative``, a fraction of each
                particle's d_eq (each particle then gets its own size h d_eq)
    order       1 (4-node) or 2 (10-node) tetrahedra; the faces are flat, so both are exact
    msh_path    if given, the mesh is also written there (gmsh .msh 4.1, physical volume i+1 =
                particle i), readable by `read_msh` (config ``mesh.shape = "file"``)
    cap_ratio   > 0: peel off the boundary caps thinner than this fraction of their longest edge
                (fdem.geometry.boundary_caps; at most HULL_CAP_VOLUME of each particle): the
                particles are then no longer exactly their hulls; 0: the hulls exactly

    Each hull is meshed alone in its body frame (`_mesh_hull`, gmsh's geo kernel: the hull
    taken as it is, no OCC healing) and its nodes are then placed, x = R X + t: the packing is
    geometry, any h and order can be meshed onto it, and the cost grows linearly with the
    number of particles (one gmsh model holding all the volumes meshes in superlinear time:
    ~3x for 2x the particles, measured). The placed meshes go into one gmsh model as discrete
    volumes, physical group i+1 = particle i, and on to dolfinx as the other generators do.
    Particles that touch stay separate bodies (no shared nodes).

    Sizes: with the default hulls (12 vertices), h = 4.5 mm gives ~345 tets per particle over
    the default size distribution (mean tet edge 4.5 mm; paper Sect. 4.1: ~350 at ~4 mm).
    """
    hulls, pls = _polyhedra_input(hulls, placements, h, order, h_relative)
    with _gmsh_model(None if h_relative else h, {"Mesh.OptimizeThreshold": HULL_OPTIMIZE_THRESHOLD}) as gmsh:
        assembly = gmsh.model.getCurrent()
        # gmsh 4.8 carries some state of the last model it meshed into the next, even across
        # finalize/initialize (the first hull came out 1 ulp different on a second call): mesh
        # the first hull once and discard it, so that every hull is meshed after a known model
        gmsh.model.add(f"{assembly}-prime")
        try:
            _mesh_hull(gmsh, hulls[0], h * hulls[0].d_eq if h_relative else h, order)
        finally:
            gmsh.model.remove()
            gmsh.model.setCurrent(assembly)
        first_node = first_elem = 1
        caps, cap_volume = 0, 0.0
        for i, (hull, (R, t)) in enumerate(zip(hulls, pls)):
            gmsh.model.add(f"{assembly}-hull-{i}")
            try:
                X, cells, removed = _mesh_hull(gmsh, hull, h * hull.d_eq if h_relative else h, order, cap_ratio)
                caps, cap_volume = caps + removed.count, cap_volume + removed.volume
            finally:
                gmsh.model.remove()
                gmsh.model.setCurrent(assembly)
            x = rigid.apply(R, t, X)
            gmsh.model.addDiscreteEntity(3, i + 1)
            gmsh.model.mesh.addNodes(3, i + 1, np.arange(first_node, first_node + len(x)), x.ravel())
            gmsh.model.mesh.addElementsByType(i + 1, _TET_TYPE[order],
                                              np.arange(first_elem, first_elem + len(cells)),
                                              (cells + first_node).ravel())
            gmsh.model.addPhysicalGroup(3, [i + 1], i + 1)
            first_node += len(x)
            first_elem += len(cells)
        mesh = _to_particle_mesh(gmsh)
        mesh.caps_removed, mesh.caps_volume = caps, cap_volume
        if msh_path is not None:
            gmsh.write(os.fspath(msh_path))
        return mesh
