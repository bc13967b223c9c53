"""The whole model's reference geometry and topology for a run's output at its end (figures,
fragment volumes), also when each MPI rank holds only some of the particles
(docs/parallel.md, "Distributing the memory"): then every rank's own rows are gathered by their
global numbers (collective), so that every rank has the same arrays as one process.

    view = whole_model.of_run(run, particles)     # after the run's set-up
    view.X, view.cell_nodes, view.fragment_labels(run.broken_cie())

Whole arrays: O(model) memory on every rank (Run.whole_model: at the end of a run, for its
figures), or on one rank (root: the ParaView frames, which rank 0 writes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fdem.analysis import fragments
from fdem.fem import dolfinx_backend
from fdem.physics import bulk as bulk_mod
from fdem.physics.contact import exterior_faces


@dataclass(eq=False)
class WholeModel:
    X: np.ndarray  # (n_nodes, 3) reference positions, the particles' nodes then those of no cell (a membrane) [m]
    cell_nodes: np.ndarray  # (n_cells, k) nodes of every cell
    particle_of_cell: np.ndarray  # (n_cells,) the sample's particle of every cell
    n_particles: int
    cell_volumes: np.ndarray  # (n_cells,) reference volumes [m^3]
    cie_cells: np.ndarray  # (n_cie, 2) the cells on the two sides of every CIE (the order of run.broken_cie())
    cie_facets: np.ndarray  # (n_cie, 2) their local faces
    exterior_cells: np.ndarray  # the particles' exterior faces: cell and local face (opposite vertex f)
    exterior_faces: np.ndarray
    n_part: int  # the particles' nodes (the first rows of X)
    _joined: np.ndarray | None = None  # fragment_labels: the pairs of cells that share a node

    @property
    def n_cells(self) -> int:
        return int(len(self.cell_nodes))

    @property
    def n_cie(self) -> int:
        return int(len(self.cie_cells))

    def fragment_labels(self, broken: np.ndarray) -> np.ndarray:
        """Fragment of every cell for the removed-CIE flags: cells joined by intact CIEs or shared
        nodes (an unbreakable, continuous particle is one piece), as Run.fragment_labels."""
        if self._joined is None:
            self._joined = fragments.node_sharing_pairs(self.cell_nodes)
        joined = self._joined
        pairs = np.concatenate([np.asarray(self.cie_cells, dtype=np.int64).reshape(-1, 2), joined])
        cut = np.concatenate([np.asarray(broken, dtype=bool), np.zeros(len(joined), dtype=bool)])
        return fragments.fragment_labels(self.n_cells, pairs, cut)


def _cohesive_whole(run):
    coh = run.cohesive
    if coh is None:
        return None
    return coh.whole if getattr(coh, "whole", None) is not None else coh


def of_run(run, particles, root: int | None = None) -> WholeModel | None:
    """The whole model of a run built on `particles` (collective on MPI ranks), on every rank;
    root: on that rank only (None on the others) when the ranks each hold some particles."""
    model = run.model
    cn = np.asarray(model.layout.cell_nodes)
    pc = np.asarray(particles.particle_of_cell)
    vol = dolfinx_backend.cell_volumes(particles.mesh)
    ext_c, ext_f = exterior_faces(dolfinx_backend.cell_vertices(particles.mesh), pc)
    coh = _cohesive_whole(run)
    cie_cells = np.zeros((0, 2), np.int32) if coh is None else np.asarray(coh.cells)
    cie_facets = np.zeros((0, 2), np.int32) if coh is None or coh.local_facets is None else np.asarray(coh.local_facets)
    part = run.partition
    num = None if part is None else part.numbering
    n_part = int(np.count_nonzero(bulk_mod.nodes_of_cells(model)))  # the nodes of no cell (a membrane) come after
    if num is None:  # every rank holds the whole model
        return WholeModel(np.asarray(model.layout.X), cn, pc, int(particles.n_particles), vol, cie_cells, cie_facets,
                          ext_c, ext_f, n_part)
    mine = part.cell_owner == part.rank
    g_node, _ = part.node_numbers(model.layout.n_nodes)
    g_cell = num.global_indices("cells")
    g_cie = num.global_indices("cies")
    n_cells, n_cie = num.whole.total("cells"), num.whole.total("cies")
    own_cie = mine[cie_cells[:, 0]] if len(cie_cells) else np.zeros(0, dtype=bool)
    own_ext = mine[ext_c]
    sent = (g_cell[mine], g_node[cn[mine]], num.ids[pc[mine]], vol[mine],
            g_cie[own_cie], g_cell[cie_cells[own_cie]], cie_facets[own_cie] if len(cie_facets) else cie_facets,
            g_cell[ext_c[own_ext]], ext_f[own_ext])
    parts = part.collect(sent, root)
    X = part.gather_rows(part.owned_nodes, np.asarray(model.layout.X), root=root)
    if parts is None:
        return None
    W_cn = np.zeros((n_cells, cn.shape[1]), dtype=cn.dtype)
    W_pc = np.zeros(n_cells, dtype=np.int64)
    W_vol = np.zeros(n_cells)
    W_cie = np.zeros((n_cie, 2), dtype=np.int64)
    W_fac = np.zeros((n_cie, 2), dtype=np.int32)
    ec, ef = [], []
    for c, nodes, p, v, k, kc, kf, xc, xf in parts:
        W_cn[c], W_pc[c], W_vol[c] = nodes, p, v
        W_cie[k] = kc
        if len(kf):
            W_fac[k] = kf
        ec.append(xc)
        ef.append(xf)
    ec, ef = np.concatenate(ec), np.concatenate(ef)
    order = np.lexsort((ef, ec))  # one process's order: by cell, then face
    n_part_whole = num.whole.total("nodes")
    return WholeModel(X, W_cn, W_pc, num.whole.n_particles, W_vol, W_cie, W_fac, ec[order].astype(np.int32),
                      ef[order].astype(np.int32), n_part_whole)

