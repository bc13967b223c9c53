"""mpirun for the tests that start MPI jobs (shared through pytest's pythonpath, like dense_system).

The environment is cleaned of this process's own MPI variables (it may itself be an MPI
singleton), and waiting ranks yield their core (`mpi_yield_when_idle`): with 2 ranks on a
2-core machine that runs other jobs, a rank that busy-polls in an exchange would take the core
from the rank it waits for. The timeout is far above the runtime (a loaded CI machine), so that
only a hang fails on it.
"""
import os
import shutil
import subprocess
import sys

import pytest

TIMEOUT_S = 3600


def mpirun(n: int, *args, cwd, timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess:
    """`mpirun -n n python args...` in cwd; skips the test if mpirun is not installed."""
    exe = shutil.which("mpirun")
    if exe is None:
        pytest.skip("mpirun not found")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "PMI_"))}
    env["OMPI_MCA_mpi_yield_when_idle"] = "1"
    return subprocess.run([exe, "--allow-run-as-root", "--oversubscribe", "-n", str(n), sys.executable, *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd)
