"""Meshes, node layouts and facet tables (CIEs and exterior faces): fdem.geometry.meshing and the
facet part of fdem.fem.dolfinx_backend."""
import numpy as np
import pytest

from fdem.fem import dolfinx_backend as B
from fdem.geometry import meshing

D = 0.06            # sphere diameter (m), the paper's grain
H = 0.02            # coarse: a few hundred tets
BOX = (0.03, 0.02, 0.01)


@pytest.fixture(scope="module")
def meshes():
    return {
        "sphere-p1": meshing.generate_sphere(D, H, order=1),
        "sphere-p2": meshing.generate_sphere(D, H, order=2),
        "box-p1": meshing.generate_box(BOX, 0.01, order=1, origin=(0.1, 0.0, -0.01)),
        "box-p2": meshing.generate_box(BOX, 0.01, order=2),
    }


def centroids(layout):
    return layout.X[layout.cell_nodes[:, :4]].mean(axis=1)


def tri_normal(x):
    """Right-hand normal of triangles x (n, >=3, 3)."""
    return np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])


def local_index(layout, cells, nodes):
    """Local dof index in cell `cells[i]` of node `nodes[i, k]` (asserts it is there)."""
    cn = layout.cell_nodes[cells]                       # (n, nd)
    hit = cn[:, None, :] == nodes[:, :, None]           # (n, k, nd)
    assert (hit.sum(axis=2) == 1).all()
    return hit.argmax(axis=2)


def check_side(layout, cells, lfacet, nodes):
    """Nodes of one facet side: in the cell, off the opposite vertex, P2 edge nodes on edges
    (0,1), (1,2), (2,0), normal pointing out of the cell."""
    loc = local_index(layout, cells, nodes)
    assert (loc[:, :3] < 4).all()
    assert (loc[:, :3] != lfacet[:, None]).all()        # facet i is opposite vertex i
    if layout.degree == 2:
        v = loc[:, :3]
        assert (loc[:, 3:] == 4 + B.EDGE_OF[v, np.roll(v, -1, axis=1)]).all()
    x = layout.X[nodes]
    n = tri_normal(x)
    assert (np.einsum("ij,ij->i", n, x[:, :3].mean(axis=1) - centroids(layout)[cells]) > 0).all()


def geometric_interior_facets(layout, particle_of_cell, size):
    """Independent of dolfinx's topology: facets found from vertex coordinates only.
    Returns (#facets shared by two cells of one particle, #shared by two particles)."""
    xv = layout.X[layout.cell_nodes[:, :4]]                               # (n, 4, 3)
    # quantize positions; the pi keeps the dyadic coordinates gmsh makes away from .5 ties
    key = np.round(xv / (np.pi * 1e-10 * size)).astype(np.int64).reshape(-1, 3)
    _, vid = np.unique(key, axis=0, return_inverse=True)                  # vertex id by position
    faces = np.sort(vid.reshape(-1, 4)[:, B.TET_FACETS], axis=2).reshape(-1, 3)
    _, inv, cnt = np.unique(faces, axis=0, return_inverse=True, return_counts=True)
    assert cnt.max() <= 2
    inv = inv.ravel()
    order = np.argsort(inv, kind="stable")
    two = np.nonzero(inv[order][1:] == inv[order][:-1])[0]
    c0, c1 = order[two] // 4, order[two + 1] // 4
    same = particle_of_cell[c0] == particle_of_cell[c1]
    return int(same.sum()), int((~same).sum())


def check_tables(pm, layout, F, size):
    nc = pm.n_cells
    nfn = 3 if layout.degree == 1 else 6
    assert F.nfn == nfn
    for name, shape in [("cie_cells", (F.n_cie, 2)), ("cie_local_facet", (F.n_cie, 2)),
                        ("cie_nodes", (F.n_cie, 2, nfn)), ("cie_particle", (F.n_cie,)),
                        ("ext_cells", (F.n_ext,)), ("ext_local_facet", (F.n_ext,)),
                        ("ext_nodes", (F.n_ext, nfn)), ("ext_particle", (F.n_ext,))]:
        a = getattr(F, name)
        assert a.shape == shape and a.dtype == np.int32 and a.flags.c_contiguous, name
    # every (cell, local facet) exactly once over both CIE sides and the exterior
    # (a continuous layout has no CIEs: its interior facets are simply not listed)
    inc = np.concatenate([F.cie_cells.ravel() * 4 + F.cie_local_facet.ravel(),
                          F.ext_cells * 4 + F.ext_local_facet])
    assert np.unique(inc).size == inc.size
    if layout.broken:
        assert 2 * F.n_cie + F.n_ext == 4 * nc
        assert np.array_equal(np.sort(inc), np.arange(4 * nc))
    # particles
    assert (F.cie_particle == pm.particle_of_cell[F.cie_cells[:, 0]]).all()
    assert (F.cie_particle == pm.particle_of_cell[F.cie_cells[:, 1]]).all()
    assert (F.ext_particle == pm.particle_of_cell[F.ext_cells]).all()
    check_side(layout, F.ext_cells, F.ext_local_facet, F.ext_nodes)
    if not layout.broken:
        assert F.n_cie == 0
        return
    n_geo, _ = geometric_interior_facets(layout, pm.particle_of_cell, size)
    assert F.n_cie == n_geo
    assert (F.cie_cells[:, 0] < F.cie_cells[:, 1]).all()
    # the two sides' nodes coincide pairwise, each side is a proper facet of its cell
    x0, x1 = layout.X[F.cie_nodes[:, 0]], layout.X[F.cie_nodes[:, 1]]
    assert np.abs(x0 - x1).max() < 1e-12 * size
    check_side(layout, F.cie_cells[:, 0], F.cie_local_facet[:, 0], F.cie_nodes[:, 0])
    # side 0's normal points from cell 0 toward cell 1
    c = centroids(layout)
    n = tri_normal(x0)
    assert (np.einsum("ij,ij->i", n, c[F.cie_cells[:, 1]] - c[F.cie_cells[:, 0]]) > 0).all()
    # each interior facet once
    key = np.sort(F.cie_nodes[:, 0, :3], axis=1)
    assert np.unique(key, axis=0).shape[0] == F.n_cie


@pytest.mark.parametrize("name", ["sphere-p1", "sphere-p2", "box-p1", "box-p2"])
@pytest.mark.parametrize("degree", [1, 2])
@pytest.mark.parametrize("broken", [True, False])
def test_facet_tables(meshes, name, degree, broken):
    pm = meshes[name]
    if pm.geometry_order > degree:
        with pytest.raises(ValueError, match="geometry order"):
            B.node_layout(pm.mesh, degree, broken)
        return
    L = B.node_layout(pm.mesh, degree, broken)
    F = B.facet_tables(pm.mesh, L, pm.particle_of_cell)
    check_tables(pm, L, F, D if name.startswith("sphere") else max(BOX))
    if name.startswith("sphere"):                   # convex, centred at 0: outward = radial
        xf = L.X[F.ext_nodes[:, :3]]
        assert (np.einsum("ij,ij->i", tri_normal(xf), xf.mean(axis=1)) > 0).all()
        on_sphere = F.ext_nodes if pm.geometry_order == 2 else F.ext_nodes[:, :3]
        assert np.allclose(np.linalg.norm(L.X[on_sphere], axis=2), D / 2, rtol=1e-9)
    else:                                           # box: normals along the axes, outward
        xf = L.X[F.ext_nodes[:, :3]]
        n = tri_normal(xf)
        n /= np.linalg.norm(n, axis=1)[:, None]
        assert np.allclose(np.abs(n).max(axis=1), 1.0, atol=1e-12)
    # the exterior is the same set of faces whether the layout is broken or not
    if broken:
        Fc = B.facet_tables(pm.mesh, B.node_layout(pm.mesh, degree, False), pm.particle_of_cell)
        assert Fc.n_ext == F.n_ext and Fc.cie_nodes.shape == (0, 2, F.nfn)
        assert np.array_equal(Fc.ext_cells, F.ext_cells)


@pytest.mark.parametrize("name", ["box-p1", "sphere-p2"])
def test_node_layout(meshes, name):
    pm = meshes[name]
    g = pm.mesh.geometry
    nd_g = 4 if pm.geometry_order == 1 else 10
    xg = g.x[g.dofmap.array.reshape(-1, nd_g)]
    L = B.node_layout(pm.mesh, 2)
    assert L.X.shape == (L.n_nodes, 3) and L.X.dtype == np.float64 and L.X.flags.c_contiguous
    assert L.cell_nodes.shape == (pm.n_cells, 10) and L.cell_nodes.dtype == np.int32
    assert L.n_nodes == 10 * pm.n_cells                       # broken: every tet owns its nodes
    assert np.array_equal(np.sort(L.cell_nodes.ravel()), np.arange(L.n_nodes))
    X = L.X[L.cell_nodes]
    assert np.abs(X[:, :nd_g] - xg).max() < 1e-15 * D          # X is the mesh geometry
    if pm.geometry_order == 1:                                  # DG2 edge nodes at midpoints
        mid = 0.5 * (X[:, B.TET_EDGES[:, 0]] + X[:, B.TET_EDGES[:, 1]])
        assert np.abs(X[:, 4:] - mid).max() < 1e-15 * D
    L1 = B.node_layout(pm.mesh, pm.geometry_order, broken=False)
    assert L1.n_nodes == g.x.shape[0]                           # continuous: one node per point
    assert np.abs(L1.X[L1.cell_nodes] - xg).max() < 1e-15 * D
    with pytest.raises(ValueError, match="degree"):
        B.node_layout(pm.mesh, 3)


def test_two_particles_touching_and_separate():
    L0 = 0.02
    for gap in (0.0, 0.005):
        boxes = [((0, 0, 0), (L0, L0, L0)), ((L0 + gap, 0, 0), (L0, L0, L0))]
        pm = meshing.generate_boxes(boxes, 0.01, order=1)
        assert pm.n_particles == 2 and pm.particle_of_cell.dtype == np.int32
        L = B.node_layout(pm.mesh, 2)
        c = centroids(L)
        assert (pm.particle_of_cell == (c[:, 0] > L0 + gap / 2)).all()   # box i -> particle i
        F = B.facet_tables(pm.mesh, L, pm.particle_of_cell)
        check_tables(pm, L, F, 2 * L0)     # includes: no CIE joins cells of two particles
        if gap == 0.0:                     # the touching faces are exterior faces of both
            xe = L.X[F.ext_nodes[:, :3]].mean(axis=1)
            on = np.abs(xe[:, 0] - L0) < 1e-9 * L0
            assert np.bincount(F.ext_particle[on], minlength=2).min() > 0
        # separate volumes share no node, even in a continuous layout
        Lc = B.node_layout(pm.mesh, 1, broken=False)
        n0 = np.unique(Lc.cell_nodes[pm.particle_of_cell == 0])
        n1 = np.unique(Lc.cell_nodes[pm.particle_of_cell == 1])
        assert np.intersect1d(n0, n1).size == 0
        check_tables(pm, Lc, B.facet_tables(pm.mesh, Lc, pm.particle_of_cell), 2 * L0)


def test_overlapping_boxes_rejected():
    with pytest.raises(ValueError, match="overlap"):
        meshing.generate_boxes([((0, 0, 0), (1, 1, 1)), ((0.5, 0.5, 0.5), (1, 1, 1))], 0.5)
    with pytest.raises(ValueError, match="lengths"):
        meshing.generate_boxes([((0, 0, 0), (1, -1, 1))], 0.5)


# ---------------------------------------------------------------------------------------------
# read_msh
# ---------------------------------------------------------------------------------------------

def _gmsh_volume(gmsh, etype):
    """Total volume of the gmsh mesh's elements of type etype (Gauss rule, exact for P2)."""
    pts, w = gmsh.model.mesh.getIntegrationPoints(etype, "Gauss4")
    _, det, _ = gmsh.model.mesh.getJacobians(etype, pts)
    return float(np.sum(np.abs(det.reshape(-1, len(w))) * w))


def _write(tmp_path, name, build, order=1, reverse_every_other=False):
    """Mesh a model built by build(gmsh) and write it; returns (path, n_tets, volume)."""
    import gmsh
    gmsh.initialize(readConfigFiles=False)  # no user gmshrc: the same meshes on any machine
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        build(gmsh)
        gmsh.model.occ.synchronize()
        gmsh.model.mesh.generate(3)
        if order == 2:
            gmsh.model.mesh.setOrder(2)
        etype = 4 if order == 1 else 11
        tags, nodes = gmsh.model.mesh.getElementsByType(etype)
        vol = _gmsh_volume(gmsh, etype)
        if reverse_every_other:     # mixed orientations: a discrete volume with swapped nodes
            nn = 4 if order == 1 else 10
            conn = nodes.reshape(-1, nn).copy()
            perm = [0, 2, 1, 3] if order == 1 else [0, 2, 1, 3, 6, 5, 4, 7, 9, 8]
            conn[::2] = conn[::2][:, perm]
            ntags, coords, _ = gmsh.model.mesh.getNodes()
            gmsh.model.add("reversed")
            v = gmsh.model.addDiscreteEntity(3)
            gmsh.model.mesh.addNodes(3, v, ntags, coords)
            gmsh.model.mesh.addElementsByType(v, etype, [], conn.ravel())
        path = str(tmp_path / name)
        gmsh.write(path)
        return path, len(tags), vol
    finally:
        gmsh.finalize()


def test_read_msh_roundtrip(tmp_path):
    def sphere(gmsh):
        v = gmsh.model.occ.addSphere(0, 0, 0, D / 2)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(3, [v], 7)
        gmsh.model.addPhysicalGroup(2, [1], 3)     # surface group: ignored by read_msh
        gmsh.option.setNumber("Mesh.MeshSizeMax", H)

    path, n, vol = _write(tmp_path, "sphere.msh", sphere, order=2)
    pm = meshing.read_msh(path)
    assert pm.n_cells == n and pm.n_particles == 1 and pm.geometry_order == 2
    assert list(pm.physical_tags) == [7]
    L = B.node_layout(pm.mesh, 2)
    assert abs(B.cell_volumes(L).sum() - vol) < 1e-10 * vol
    check_tables(pm, L, B.facet_tables(pm.mesh, L, pm.particle_of_cell), D)

    def two_boxes_fragmented(gmsh):             # conformal interface, no physical groups
        a = gmsh.model.occ.addBox(0, 0, 0, 0.02, 0.02, 0.02)
        b = gmsh.model.occ.addBox(0.02, 0, 0, 0.02, 0.02, 0.02)
        gmsh.model.occ.fragment([(3, a)], [(3, b)])
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.01)

    path, n, vol = _write(tmp_path, "boxes.msh", two_boxes_fragmented)
    pm = meshing.read_msh(path)
    assert pm.n_cells == n and pm.n_particles == 2 and pm.geometry_order == 1
    L = B.node_layout(pm.mesh, 1)
    assert abs(B.cell_volumes(L).sum() - 1.6e-5) < 1e-12 * 1.6e-5
    F = B.facet_tables(pm.mesh, L, pm.particle_of_cell)
    check_tables(pm, L, F, 0.04)
    # the shared interface: its facets are exterior once per side, never CIEs
    inside, across = geometric_interior_facets(L, pm.particle_of_cell, 0.04)
    assert across > 0 and F.n_cie == inside
    xe = L.X[F.ext_nodes].mean(axis=1)
    on = np.abs(xe[:, 0] - 0.02) < 1e-12
    assert on.sum() == 2 * across
    assert np.bincount(F.ext_particle[on]).tolist() == [across, across]
    with pytest.raises(ValueError, match="share nodes"):
        B.facet_tables(pm.mesh, B.node_layout(pm.mesh, 1, broken=False), pm.particle_of_cell)


def test_read_msh_physical_groups(tmp_path):
    def three_boxes(groups):
        def build(gmsh):
            for i in range(3):
                gmsh.model.occ.addBox(0.03 * i, 0, 0, 0.02, 0.02, 0.02)
            gmsh.model.occ.synchronize()
            for tag, vols in groups.items():
                gmsh.model.addPhysicalGroup(3, vols, tag)
            gmsh.option.setNumber("Mesh.MeshSizeMax", 0.01)
            gmsh.option.setNumber("Mesh.SaveAll", 1)     # keep volumes outside the groups
        return build

    # one particle made of volumes 1 and 3, volume 2 in no group: dropped with a warning
    path, n, _ = _write(tmp_path, "groups.msh", three_boxes({5: [1, 3]}))
    with pytest.warns(UserWarning, match="no physical group"):
        pm = meshing.read_msh(path)
    assert pm.n_particles == 1 and list(pm.physical_tags) == [5]
    assert abs(B.cell_volumes(B.node_layout(pm.mesh, 1)).sum() - 2 * 0.02 ** 3) < 1e-18
    # two groups -> particles ordered by tag
    path, n, _ = _write(tmp_path, "groups2.msh", three_boxes({9: [1], 4: [2, 3]}))
    pm = meshing.read_msh(path)
    assert pm.n_cells == n and list(pm.physical_tags) == [4, 9]
    c = centroids(B.node_layout(pm.mesh, 1))
    assert (pm.particle_of_cell == (c[:, 0] < 0.02)).all()      # volume 1 is tag 9 -> id 1
    # a volume in two groups is ambiguous
    path, _, _ = _write(tmp_path, "groups3.msh", three_boxes({1: [1, 2], 2: [2, 3]}))
    with pytest.raises(ValueError, match="physical groups"):
        meshing.read_msh(path)


@pytest.mark.parametrize("order", [1, 2])
def test_read_msh_mixed_orientation(tmp_path, order):
    def box(gmsh):
        gmsh.model.occ.addBox(0, 0, 0, *BOX)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.01)

    path, n, vol = _write(tmp_path, "rev.msh", box, order=order, reverse_every_other=True)
    pm = meshing.read_msh(path)
    L = B.node_layout(pm.mesh, 2)
    det = B._jacobian_dets(L.X[L.cell_nodes], 2, np.array([[0.25, 0.25, 0.25]]))[:, 0]
    assert (det > 0).any() and (det < 0).any()      # both orientations reach the tables
    assert pm.n_cells == n
    assert abs(B.cell_volumes(L).sum() - np.prod(BOX)) < 1e-12 * np.prod(BOX)
    check_tables(pm, L, B.facet_tables(pm.mesh, L, pm.particle_of_cell), max(BOX))


def test_read_msh_errors(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        meshing.read_msh(tmp_path / "nope.msh")
    bad = tmp_path / "garbage.msh"
    bad.write_text("$MeshFormat\nthis is not a mesh\n")
    with pytest.raises(ValueError, match="could not read|no 3D"):
        meshing.read_msh(bad)

    import gmsh
    gmsh.initialize(readConfigFiles=False)  # no user gmshrc: the same meshes on any machine
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.model.mesh.generate(2)
        gmsh.write(str(tmp_path / "surface.msh"))
        gmsh.clear()
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.model.mesh.setTransfiniteAutomatic()   # structured hexahedra
        gmsh.model.mesh.generate(3)
        gmsh.write(str(tmp_path / "hex.msh"))
    finally:
        gmsh.finalize()
    with pytest.raises(ValueError, match="no 3D tetrahedral"):
        meshing.read_msh(tmp_path / "surface.msh")
    with pytest.raises(ValueError, match="non-tetrahedral"):
        meshing.read_msh(tmp_path / "hex.msh")


# ---------------------------------------------------------------------------------------------
# generator arguments, gmsh session handling, determinism
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    (dict(h=0.0), "h must"), (dict(h=-1.0), "h must"), (dict(h=float("nan")), "h must"),
    (dict(order=3), "order"), (dict(diameter=0.0), "diameter"),
    (dict(center=(0, 0)), "center"), (dict(h=10.0), "could not mesh")])
def test_generator_errors(kwargs, match):
    args = dict(diameter=D, h=H, order=2)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        meshing.generate_sphere(**args)


def test_bad_particle_of_cell(meshes):
    pm = meshes["box-p1"]
    L = B.node_layout(pm.mesh, 1)
    with pytest.raises(ValueError, match="particle_of_cell"):
        B.facet_tables(pm.mesh, L, pm.particle_of_cell[:-1])


def test_existing_gmsh_session_untouched_and_deterministic():
    import gmsh
    gmsh.initialize(readConfigFiles=False)  # no user gmshrc: the same meshes on any machine
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 123.0)
        gmsh.model.add("user-model")
        a = meshing.generate_sphere(D, H, order=1)
        b = meshing.generate_sphere(D, H, order=1)
        assert gmsh.model.getCurrent() == "user-model"          # session still alive, as left
        assert gmsh.option.getNumber("Mesh.MeshSizeMax") == 123.0
    finally:
        gmsh.finalize()
    c = meshing.generate_sphere(D, H, order=1)                  # fresh session afterwards
    xa, xb, xc = (B.node_layout(m.mesh, 1).X for m in (a, b, c))
    assert a.n_cells == b.n_cells == c.n_cells
    assert np.array_equal(xa, xb) and np.array_equal(xa, xc)
