"""The short triaxial test of tests/experiments/test_triaxial_experiment.py (the tiny sample,
breakable, consolidation then shearing to 0.2 %) on as many MPI ranks as the script is started
with (mpirun -n N python tiny_triaxial_run.py OUT [--next-rank] [--kill-at EPS] [--resume]
[more --set items]): the particles split over the ranks (fdem.parallel). --next-rank: at every
migration step (run.migrate_every) every particle moves to the next rank, instead of where the
bisection of the centroids puts it. --kill-at EPS: every rank stops at the first history row of
the shearing past eps_a = EPS (exit code 3), leaving its checkpoint; --resume: continues OUT's
checkpoint. Rank 0 writes the run folder OUT. Used by tests/parallel/test_distributed_run.py."""

import sys
from pathlib import Path

from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from test_triaxial_experiment import SHORT  # noqa: E402

from fdem import config  # noqa: E402
from fdem.experiments import triaxial  # noqa: E402

if __name__ == "__main__":
    args = sys.argv[2:]
    kill_at = float(args[args.index("--kill-at") + 1]) if "--kill-at" in args else None
    flags = {"--next-rank", "--resume"}
    sets = [a for i, a in enumerate(args) if a not in flags and a != "--kill-at" and (i == 0 or args[i - 1] != "--kill-at")]
    cfg = config.load(triaxial.SCHEMA, None, SHORT + ["run.threads=1", "triaxial.checkpoint_minutes=0", *sets], 1)
    test = triaxial.TriaxialTest(cfg, comm=MPI.COMM_WORLD)
    run = test.engine
    if "--next-rank" in args and run.partition is not None:
        run.rebalance = lambda: run.migrate(((run.partition.owner + 1) % run.partition.size).astype("int32"))

    def kill(run, row):  # an interruption in the shearing, on every rank at the same row
        if kill_at is not None and row["stage"] == 1 and row["eps_a"] > kill_at:
            sys.exit(3)

    test.run(Path(sys.argv[1]), progress=False, resume="--resume" in args, observers=[kill])
