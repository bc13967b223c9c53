"""fdem.parallel.blocks: the model of some of a sample's particles numbers them as the whole
sample's model does, shifted by per-particle offsets (the foundation of a rank that meshes only
its own particles, docs/parallel.md). Checked bitwise on the committed tiny sample (19
particles), P1 and P2, broken and continuous layouts."""

from pathlib import Path

import numpy as np
import pytest

from fdem.errors import ConfigError
from fdem.fem import dolfinx_backend as backend
from fdem.parallel.blocks import KINDS, ParticleBlocks, edge_length_sums, particle_counts
from fdem.samples import sample as sample_mod

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "tiny_sample"
SUBSETS = ([3, 4, 11], [0, 18], [7])
RHO = 2650.0


def model_of(mesh, order: int, broken: bool) -> dict:
    lay = backend.node_layout(mesh.mesh, order, broken=broken)
    dg = lay if broken else backend.node_layout(mesh.mesh, order, broken=True)
    tab = backend.facet_tables(mesh.mesh, dg, mesh.particle_of_cell)
    # the layout's nodes (continuous: the merged nodes); the facets are the DG layout's
    counts = particle_counts(mesh.particle_of_cell, lay.cell_nodes, tab.cie_particle, tab.ext_particle, mesh.n_particles)
    return {"mesh": mesh, "layout": lay, "dg": dg, "tables": tab, "mass": backend.lumped_mass(lay, RHO), "counts": counts}


@pytest.fixture(scope="module", params=[1, 2], ids=["P1", "P2"])
def meshes(request):
    sample = sample_mod.load(SAMPLE)
    order = request.param
    whole = sample.mesh(0.5, order=order, h_relative=True)
    subs = {tuple(ids): sample.mesh(0.5, order=order, h_relative=True, ids=ids) for ids in SUBSETS}
    return order, whole, subs


@pytest.mark.parametrize("broken", [True, False], ids=["broken", "continuous"])
def test_a_subset_of_the_particles_is_numbered_as_the_whole_sample_shifted(meshes, broken):
    order, whole_mesh, subs = meshes
    whole = model_of(whole_mesh, order, broken)
    blocks = ParticleBlocks(whole["counts"])
    assert blocks.total("cells") == whole_mesh.n_cells and blocks.total("nodes") == whole["layout"].n_nodes
    assert blocks.total("cies") == whole["tables"].n_cie and blocks.total("ext") == whole["tables"].n_ext
    for ids, sub_mesh in subs.items():
        sub = model_of(sub_mesh, order, broken)
        assert np.array_equal(sub_mesh.particle_ids, ids)
        assert np.array_equal(sub["counts"], whole["counts"][list(ids)])
        g = {k: blocks.global_indices(k, list(ids)) for k in KINDS}
        gdg = ParticleBlocks(model_of(whole_mesh, order, True)["counts"]).global_indices("nodes", list(ids))
        lay, wl = sub["layout"], whole["layout"]
        assert np.array_equal(g["nodes"][lay.cell_nodes], wl.cell_nodes[g["cells"]])
        assert np.array_equal(lay.X, wl.X[g["nodes"]])  # bitwise: the same coordinates
        assert np.array_equal(sub["mass"], whole["mass"][g["nodes"]])  # the lumped masses too
        st, wt = sub["tables"], whole["tables"]
        assert np.array_equal(g["cells"][st.cie_cells], wt.cie_cells[g["cies"]])
        assert np.array_equal(st.cie_local_facet, wt.cie_local_facet[g["cies"]])
        assert np.array_equal(gdg[st.cie_nodes], wt.cie_nodes[g["cies"]])
        assert np.array_equal(g["cells"][st.ext_cells], wt.ext_cells[g["ext"]])
        assert np.array_equal(st.ext_local_facet, wt.ext_local_facet[g["ext"]])
        assert np.array_equal(gdg[st.ext_nodes], wt.ext_nodes[g["ext"]])
        assert np.array_equal(np.asarray(ids)[st.cie_particle], wt.cie_particle[g["cies"]])


class FakeComm:
    """allgather of what the ranks hold: the test plays every rank."""

    def __init__(self, parts):
        self.parts = parts

    def allgather(self, _mine):
        return self.parts


def test_the_blocks_gathered_from_the_ranks_counts_are_the_whole_models(meshes):
    order, whole_mesh, subs = meshes
    whole = model_of(whole_mesh, order, True)
    ids0 = np.array([0, 1, 2, 5, 8, 13])
    ids1 = np.setdiff1d(np.arange(whole_mesh.n_particles), ids0)
    edge = np.arange(whole_mesh.n_particles) + 0.5
    box = np.arange(6.0 * whole_mesh.n_particles).reshape(-1, 6)
    parts = [(ids0, whole["counts"][ids0], edge[ids0], box[ids0]), (ids1, whole["counts"][ids1], edge[ids1], box[ids1])]
    mine = ParticleBlocks(whole["counts"][ids0], edge[ids0], box[ids0])
    got = ParticleBlocks.gather(FakeComm(parts), ids0, mine, whole_mesh.n_particles)
    assert np.array_equal(got.counts, whole["counts"]) and np.array_equal(got.offsets[-1], whole["counts"].sum(axis=0))
    assert np.array_equal(got.edge_sum, edge) and np.array_equal(got.box, box)
    assert np.array_equal(got.extent()[0], box[:, :3].min(axis=0)) and np.array_equal(got.extent()[1], box[:, 3:].max(axis=0))
    with pytest.raises(ValueError, match="meshed on no rank"):
        ParticleBlocks.gather(FakeComm(parts[:1]), ids0, mine, whole_mesh.n_particles)
    with pytest.raises(ValueError, match="meshed on two ranks"):
        ParticleBlocks.gather(FakeComm(parts + parts[:1]), ids0, mine, whole_mesh.n_particles)


def test_bad_particle_ids_and_a_model_not_numbered_by_particle_are_refused(meshes):
    order, whole_mesh, _ = meshes
    sample = sample_mod.load(SAMPLE)
    for ids, what in (([4, 3], "increase strictly"), ([2, 2], "increase strictly"), ([19], "within 0..18"),
                      ([], "no particles"), ([1.5], "integer")):
        with pytest.raises(ConfigError, match=what):
            sample.mesh(0.5, order=order, h_relative=True, ids=ids)
    whole = model_of(whole_mesh, order, True)
    with pytest.raises(ValueError, match="increase strictly"):
        ParticleBlocks(whole["counts"]).global_indices("cells", [5, 1])
    with pytest.raises(ValueError, match="non-negative"):
        ParticleBlocks(-whole["counts"])
    t = whole["tables"]
    pc = whole_mesh.particle_of_cell
    swapped = pc.copy()
    swapped[[0, -1]] = swapped[[-1, 0]]  # a cell of the last particle numbered first
    with pytest.raises(ValueError, match="cells of the model are not numbered particle by particle"):
        particle_counts(swapped, whole["layout"].cell_nodes, t.cie_particle, t.ext_particle, whole_mesh.n_particles)
    cn = whole["layout"].cell_nodes.copy()
    cn[0, 0] = cn[-1, 0]  # particle 0 uses a node of the last particle
    with pytest.raises(ValueError, match="nodes of the model are not numbered particle by particle"):
        particle_counts(pc, cn, t.cie_particle, t.ext_particle, whole_mesh.n_particles)


@pytest.mark.parametrize("breakable,numbering", [("all", "cell"), ("0,3,7,12,18", "facet")], ids=["all-cell", "some-facet"])
def test_the_breakable_model_of_a_subset_is_the_whole_models_restriction(meshes, breakable, numbering):
    """build_breakable_model of some of the particles, told the whole sample's blocks, gives
    bitwise the whole model's nodes, masses, element bounds, l_e and CIEs (nodes, cells,
    strengths) of those particles; unbreakable particles (merged layout) and the membrane's
    extra nodes included."""
    from fdem.physics.bulk import MATERIAL, build_breakable_model
    from fdem.physics.cohesive import COHESIVE

    order, whole_mesh, subs = meshes
    mat, coh = MATERIAL.defaults(), {**COHESIVE.defaults(), "breakable": breakable, "numbering": numbering, "ft_cov": 0.3}
    rng = np.random.default_rng(1)
    extra = (rng.random((7, 3)), rng.random(7) + 0.1)
    wm, wc = build_breakable_model(whole_mesh, order, mat, coh, seed=5, extra_nodes=extra)
    whole = wm.numbering.whole
    n_whole = whole.total("nodes")
    assert wm.layout.n_nodes == n_whole + 7 and wc.n_cie == whole.total("cies")
    for ids, sub_mesh in subs.items():
        def gather(got_ids, part):  # what the ranks would gather: check this rank's share, answer the whole
            assert np.array_equal(got_ids, ids)
            assert np.array_equal(part.counts, whole.counts[list(ids)]) and np.array_equal(part.edge_sum, whole.edge_sum[list(ids)])
            return whole

        m, c = build_breakable_model(sub_mesh, order, mat, coh, seed=5, extra_nodes=extra, gather=gather)
        num = m.numbering
        gn = np.concatenate([num.global_indices("nodes"), n_whole + np.arange(7)])  # the extra nodes after the particles'
        gc, gi = num.global_indices("cells"), num.global_indices("cies")
        assert np.array_equal(m.layout.X, wm.layout.X[gn]) and np.array_equal(m.mass, wm.mass[gn])
        assert np.array_equal(gn[m.layout.cell_nodes], wm.layout.cell_nodes[gc])
        assert np.array_equal(m.element_mass, wm.element_mass[gc]) and np.array_equal(m.omega2_elements, wm.omega2_elements[gc])
        assert c.l_e == wc.l_e and c.kn == wc.kn and c.n_cie == gi.size
        assert np.array_equal(gc[c.cells], wc.cells[gi])
        assert np.array_equal(gn[c.inputs["cie_nodes"]], wc.inputs["cie_nodes"][gi])
        assert np.array_equal(c.ft, wc.ft[gi]) and np.array_equal(c.c, wc.c[gi])
        assert np.array_equal(c.local_facets, wc.local_facets[gi])
    with pytest.raises(ConfigError, match="pass gather="):
        build_breakable_model(subs[(7,)], order, mat, coh, seed=5)


def test_the_mean_element_size_by_particle_is_the_plain_mean_to_rounding(meshes):
    """l_e from the per-particle correctly rounded sums (the same for any split over ranks)
    against numpy's mean over all the tets' edges: equal to rounding (measured: 0 or 1 ulp)."""
    from fdem.physics.cohesive import mean_element_size

    order, whole_mesh, _ = meshes
    m = model_of(whole_mesh, order, True)
    lay = m["layout"]
    blocks = ParticleBlocks(m["counts"], edge_length_sums(lay.X, lay.cell_nodes, whole_mesh.particle_of_cell, whole_mesh.n_particles))
    assert blocks.mean_element_size() == pytest.approx(mean_element_size(lay.X, lay.cell_nodes), rel=1e-15)
    some = np.zeros(whole_mesh.n_particles, dtype=bool)
    some[[2, 9]] = True
    cells = np.flatnonzero(some[whole_mesh.particle_of_cell])
    assert blocks.mean_element_size(some) == pytest.approx(mean_element_size(lay.X, lay.cell_nodes, cells), rel=1e-15)
