"""The membrane shared out over MPI ranks (membrane::Elements::set_partition, docs/parallel.md):
each rank computes the triangles at its nodes and the ranks trade node forces and energies at
every compute, so that every rank reads what one process computes, bit for bit."""

from pathlib import Path

import numpy as np
import pytest

from mpi_run import mpirun

SCRIPT = Path(__file__).with_name("membrane_ranks_run.py")


@pytest.mark.parametrize("ranks", [2, 3])
def test_the_membrane_shared_out_over_ranks_gives_the_forces_and_energy_of_the_whole_membrane_bitwise(tmp_path, ranks):
    out = tmp_path / "m.npz"
    p = mpirun(ranks, SCRIPT, out, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    d = np.load(out)
    assert int(d["ranks"]) == ranks and bool(d["distributed"])
    for k in ("forces", "binding_forces", "energy", "top", "bottom", "stretch", "stress", "state"):
        np.testing.assert_array_equal(d[f"shared_{k}"], d[f"whole_{k}"], err_msg=k)
    f = d["whole_forces"]
    assert np.abs(f).max() > 1.0 and d["whole_energy"][0] > 0.0  # a deformed, loaded membrane
    assert np.all(f[:7] == 0.0)  # the nodes before the membrane's carry none of its force
    assert np.any(d["whole_state"] == 0) and np.any(d["whole_state"] != 0)  # taut and wrinkled triangles
    # each rank computes its share of the rows and the bands of triangles at its seams (2 per
    # column per seam, a seam inside a row touching two bands): ~1/ranks of them, not all
    n, n_theta = int(d["n_triangles"]), int(d["n_theta"])
    counts = d["counts"]
    assert counts.sum() >= n and np.all(counts <= n / ranks + 8 * n_theta), counts
    assert "one owner per node" in str(d["bad"])
    assert "use compute()" in str(d["refused"])  # a bare update() would leave the shared node forces stale
