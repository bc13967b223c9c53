"""The short triaxial test of tests/experiments/test_triaxial_experiment.py (the tiny sample,
breakable, consolidation then shearing to 0.2 %) on as many MPI ranks as the script is started
with (mpirun -n N python tiny_triaxial_run.py OUT [--next-rank] [more --set items]): the particles
split over the ranks (fdem.parallel). --next-rank: at every migration step (run.migrate_every)
every particle moves to the next rank, instead of where the bisection of the centroids puts it.
Rank 0 writes the run folder OUT. Used by tests/parallel/test_distributed_run.py."""

import sys
from pathlib import Path

from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from test_triaxial_experiment import SHORT  # noqa: E402

from fdem import config  # noqa: E402
from fdem.experiments import triaxial  # noqa: E402

if __name__ == "__main__":
    args = sys.argv[2:]
    cfg = config.load(triaxial.SCHEMA, None, SHORT + ["run.threads=1", "triaxial.checkpoint_minutes=0", *[a for a in args if a != "--next-rank"]], 1)
    test = triaxial.TriaxialTest(cfg, comm=MPI.COMM_WORLD)
    run = test.engine
    if "--next-rank" in args and run.partition is not None:
        run.rebalance = lambda: run.migrate(((run.partition.owner + 1) % run.partition.size).astype("int32"))
    test.run(Path(sys.argv[1]), progress=False)
