"""Meshing placed convex hulls with gmsh's geo kernel (meshing.generate_polyhedra): one volume
per particle, exact volumes (flat faces) for P1 and P2, the .msh round trip through read_msh."""
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fdem.errors import ConfigError
from fdem.fem import dolfinx_backend as B
from fdem.geometry import meshing, polyhedra, rigid
from fdem.samples import sample as sample_mod

D = [0.009, 0.014, 0.018, 0.027]        # m: the paper's range


@pytest.fixture(scope="module")
def sample():
    rng = np.random.default_rng(0)
    hulls = polyhedra.random_hulls(D, rng)
    placements = [(R, np.array([0.04 * i, 0.01 * i, -0.02])) for i, R in
                  enumerate(rigid.random_rotations(rng, len(D)))]
    return hulls, placements


@pytest.fixture(scope="module")
def meshes(sample, tmp_path_factory):
    hulls, pl = sample
    path = tmp_path_factory.mktemp("msh") / "poly.msh"
    return {1: meshing.generate_polyhedra(hulls, pl, 0.006, 1),
            2: meshing.generate_polyhedra(hulls, pl, 0.006, 2, msh_path=path),
            "path": path}


def per_particle(m, values):
    return np.bincount(m.particle_of_cell, values, minlength=m.n_particles)


@pytest.mark.parametrize("order", [1, 2])
def test_volumes_tags_and_cells(sample, meshes, order):
    hulls, pl = sample
    m = meshes[order]
    assert m.n_particles == len(hulls) and m.geometry_order == order
    assert m.physical_tags.tolist() == [1, 2, 3, 4]
    vol = per_particle(m, B.cell_volumes(m.mesh))
    ref = np.array([h.volume for h in hulls])
    assert np.abs(vol / ref - 1).max() < 1e-10
    # every cell of particle i lies in hull i (its vertex mean inside all face planes)
    nd = 4 if order == 1 else 10
    x = m.mesh.geometry.x[m.mesh.geometry.dofmap.array.reshape(-1, nd)[:, :4]].mean(axis=1)
    for i, (h, (R, t)) in enumerate(zip(hulls, pl)):
        P = h.placed(R, t)
        off = np.einsum("ij,ij->i", P.normals, P.vertices[h.triangles[:, 0]])
        xi = x[m.particle_of_cell == i]
        assert len(xi) > 10 and (xi @ P.normals.T - off).max() < 0
    counts = np.bincount(m.particle_of_cell)
    assert np.all(np.diff(counts) > 0)                    # bigger particle, more tets (fixed h)


def test_p1_and_p2_share_the_tets(meshes):
    assert meshes[1].n_cells == meshes[2].n_cells
    assert np.array_equal(np.bincount(meshes[1].particle_of_cell), np.bincount(meshes[2].particle_of_cell))


def test_relative_size(sample):
    hulls, pl = sample
    m = meshing.generate_polyhedra(hulls, pl, 0.35, 1, h_relative=True)
    counts = np.bincount(m.particle_of_cell)
    absolute = np.bincount(meshing.generate_polyhedra(hulls, pl, 0.35 * 0.018, 1).particle_of_cell)
    # the same size relative to d_eq: about the same count whatever d_eq (27/9 = 3 in d)
    assert counts.max() / counts.min() < 2.0 < absolute.max() / absolute.min()
    vol = per_particle(m, B.cell_volumes(m.mesh))
    assert np.abs(vol / [h.volume for h in hulls] - 1).max() < 1e-10


def test_written_file_reads_back(meshes):
    m, r = meshes[2], meshing.read_msh(meshes["path"])
    assert r.n_particles == m.n_particles and r.geometry_order == 2
    assert np.array_equal(r.physical_tags, m.physical_tags)
    assert np.array_equal(np.bincount(r.particle_of_cell), np.bincount(m.particle_of_cell))
    assert np.allclose(per_particle(r, B.cell_volumes(r.mesh)), per_particle(m, B.cell_volumes(m.mesh)),
                       rtol=1e-12, atol=0)

    # the same cells: pair them by centroid, then their nodes by position (both within 1e-12 m)
    xm = m.mesh.geometry.x[m.mesh.geometry.dofmap.array.reshape(-1, 10)]
    xr = r.mesh.geometry.x[r.mesh.geometry.dofmap.array.reshape(-1, 10)]
    dist, j = cKDTree(xr.mean(axis=1)).query(xm.mean(axis=1))
    assert dist.max() < 1e-12 and len(np.unique(j)) == len(j)
    assert np.array_equal(r.particle_of_cell[j], m.particle_of_cell)
    node_dist = np.linalg.norm(xm[:, :, None, :] - xr[j][:, None, :, :], axis=3).min(axis=2)
    assert node_dist.max() < 1e-12


def test_default_placement_is_the_body_frame(sample):
    hulls, _ = sample
    m = meshing.generate_polyhedra(hulls[:1], None, 0.006)
    x = m.mesh.geometry.x
    assert np.abs(x.min(axis=0) - hulls[0].vertices.min(axis=0)).max() < 1e-15


@pytest.mark.parametrize("change, name", [
    (dict(h=0.0), "h \\(element size\\)"),
    (dict(h=float("nan")), "h \\(element size\\)"),
    (dict(order=3), "order"),
    (dict(placements="short"), "placements"),
    (dict(placements="reflect"), "placements\\[0\\]"),
    (dict(hulls="junk"), "hulls"),
])
def test_bad_input(sample, change, name):
    hulls, pl = sample
    args = dict(hulls=hulls, placements=pl, h=0.006, order=1)
    if change.get("placements") == "short":
        change = dict(placements=pl[:2])
    elif change.get("placements") == "reflect":
        change = dict(placements=[(-np.eye(3), np.zeros(3))] + pl[1:])
    elif change.get("hulls") == "junk":
        change = dict(hulls=[1, 2, 3, 4])
    with pytest.raises(ConfigError, match=name):
        meshing.generate_polyhedra(**(args | change))


def test_the_same_hulls_give_the_same_mesh_to_the_last_bit_on_every_call():
    """gmsh carries state from one model to the next (even across finalize): the committed tiny
    sample meshed three times in one process must give bitwise the same nodes each time (without
    the priming in generate_polyhedra its first hull differed by 1 ulp from call to call)."""
    s = sample_mod.load(Path(__file__).resolve().parents[1] / "data" / "tiny_sample")
    x = [np.asarray(meshing.generate_polyhedra(s.hulls, s.placements, 0.008).mesh.geometry.x) for _ in range(3)]
    assert np.array_equal(x[0], x[1]) and np.array_equal(x[1], x[2])


def test_p2_edge_nodes_are_the_exact_midpoints_whatever_was_meshed_before():
    """The P2 edge nodes of the flat-faced hulls are placed at their edges' midpoints (gmsh's are
    off by ~1e-14 m, and a P2 mesh made after a P1 one in the same process moved 2 nodes by
    1.7e-18 m): the tiny sample's P2 mesh is bitwise the same before and after a P1 mesh."""
    s = sample_mod.load(Path(__file__).resolve().parents[1] / "data" / "tiny_sample")
    first = meshing.generate_polyhedra(s.hulls, s.placements, 0.008, 2)
    meshing.generate_polyhedra(s.hulls, s.placements, 0.008, 1)
    again = meshing.generate_polyhedra(s.hulls, s.placements, 0.008, 2)
    assert np.array_equal(first.mesh.geometry.x, again.mesh.geometry.x)
    lay = B.node_layout(first.mesh, 2, broken=True)
    x = lay.X[lay.cell_nodes]  # basix order: edges [[2,3],[1,3],[1,2],[0,3],[0,2],[0,1]] after the vertices
    for k, (a, b) in enumerate([[2, 3], [1, 3], [1, 2], [0, 3], [0, 2], [0, 1]]):
        # exact in the body frame; the placement x = R X + t rounds (measured 9.7e-17 m)
        assert np.abs(x[:, 4 + k] - 0.5 * (x[:, a] + x[:, b])).max() < 5e-16  # gmsh's: 1.6e-14
