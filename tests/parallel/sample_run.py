"""The short packing of tests/experiments/test_sample.py (the tiny preset, every stage bounded in
time) on as many MPI ranks as the script is started with (mpirun -n N python sample_run.py OUT
[more --set items]): the packing's particles split over the ranks. Rank 0 writes the sample folder OUT. Used by
tests/parallel/test_distributed_run.py."""

import sys
from pathlib import Path

from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from test_sample import SHORT  # noqa: E402

from fdem import config  # noqa: E402
from fdem.experiments import sample as sample_exp  # noqa: E402

if __name__ == "__main__":
    cfg = config.load(sample_exp.SCHEMA, None, SHORT + ["run.threads=1", *sys.argv[2:]], 0)
    sample_exp.make_sample(cfg, Path(sys.argv[1]), progress=False, log=lambda *a: None, comm=MPI.COMM_WORLD)
