"""The membrane term shared out over as many MPI ranks as the script is started with
(membrane::Elements::set_partition), against the same term computed whole on every rank.

    mpirun -n N python membrane_ranks_run.py OUT.npz

A membrane cylinder (particle nodes before it in the layout, as in a triaxial test) is deformed
by a fixed random field; every rank computes the term twice: whole (no partition) and shared out.
Rank 0 writes OUT.npz: both node forces, stored energies, ring forces and per-triangle outputs,
every rank's count of computed triangles, and the errors a bad owner array and a bare update()
of the shared-out term raise.
"""

import sys

import numpy as np
from mpi4py import MPI

from fdem import _kernels
from fdem.physics import membrane as mm


def main(out: str) -> None:
    comm = MPI.COMM_WORLD
    size, rank = comm.Get_size(), comm.Get_rank()
    mesh = mm.cylinder_membrane(0.04, 0.08, z0=0.0, edge_length=0.006)
    m = mm.membrane_config({"thickness": 0.002})
    n_particle = 7  # nodes of no triangle before the membrane's
    X = np.vstack([np.zeros((n_particle, 3)), mesh.X])
    rng = np.random.default_rng(3)
    x = X + 0.004 * rng.standard_normal(X.shape)
    r = np.linalg.norm(X[:, :2], axis=1, keepdims=True)
    x[:, :2] += 0.3 * X[:, :2] * (r > 0)  # stretched around the axis: taut, some triangles wrinkled
    whole = mm.build_membrane(mesh, m, X, n_particle)
    shared = mm.build_membrane(mesh, m, X, n_particle)

    class Part:  # what Membrane.distribute reads of a fdem.parallel.Partition
        pass

    part = Part()
    part.comm = comm
    part.kernel = _kernels.parallel.Communicator(comm.py2f())
    shared.distribute(part)
    for t in (whole, shared):
        t.kernel.compute(x, step=5)
    shared.kernel.share_output()
    refused = ""
    try:
        shared.kernel.update(x)
    except ValueError as e:
        refused = str(e)
    bad = ""
    try:
        shared.kernel.set_partition(part.kernel, np.zeros(3, dtype=np.int32))
    except ValueError as e:
        bad = str(e)
    counts = comm.gather(int(shared.kernel.n_active_triangles), root=0)
    if rank == 0:
        res = {}
        for name, t in (("whole", whole), ("shared", shared)):
            k = t.kernel
            res[f"{name}_forces"] = k.node_forces()
            res[f"{name}_binding_forces"] = k.forces()
            res[f"{name}_energy"] = np.array([k.energy()["stored"], k.stored_energy()])
            res[f"{name}_top"] = t.ring_force("top")
            res[f"{name}_bottom"] = t.ring_force("bottom")
            res[f"{name}_stretch"] = k.stretch
            res[f"{name}_stress"] = k.stress
            res[f"{name}_state"] = k.state
        np.savez(out, counts=np.array(counts), n_triangles=int(whole.kernel.n_triangles), n_theta=int(mesh.n_theta), ranks=size,
                 distributed=bool(shared.kernel.distributed), bad=bad, refused=refused, **res)


if __name__ == "__main__":
    main(sys.argv[1])
