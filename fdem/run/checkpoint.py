"""Checkpoints of a run: the whole state in one HDF5 file (docs/triaxial.md, "Checkpoints").

    checkpoint.write(path, run, state={...}, config_text=text)    # atomic: path.tmp, then rename
    ck = checkpoint.read(path)                                      # ck.ranks, ck.state, ck.config_text
    ck.restore(run)                                                 # a run built from the same config

The C++ side (solver::ExplicitSolver::save) archives positions, velocities, loads, prescribed
dofs, energies and every force term's history (CIE damage and removals, contact couples and
their friction springs, platens and servos, membrane, pressure ramp) with section tags that
refuse a state of another model. This file adds the Python side: the protocol's position (stage
and the step it began at), the history rows so far, the experiment's own state (a JSON dict),
and the resolved configuration, which a resumed run must match.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from fdem.errors import ConfigError

# The layout of the C++ archives: raised whenever a term's save/load changes (2: the contact's
# entry-check statistics; 3: both contacts' per-couple distance bounds; 4: the contact's ghost
# elements on MPI ranks; 5: the membrane's rank count and, on MPI ranks, the node forces its
# ranks traded; 6: the contact's per-pair separating axes), so that an older checkpoint is
# refused by name instead of misread.
FORMAT = "fdem-checkpoint-6"


def config_digest(config_text: str) -> str:
    return hashlib.sha256(config_text.encode()).hexdigest()


@dataclass
class Checkpoint:
    ranks: list  # every rank's solver archive in rank order (one for one process), None where not read (docs/parallel.md)
    state: dict
    config_text: str
    path: Path

    def check_config(self, config_text: str) -> None:
        """One clear error when the run to resume has another configuration."""
        if config_digest(config_text) != config_digest(self.config_text):
            ours, theirs = set(config_text.splitlines()), set(self.config_text.splitlines())
            diff = sorted(theirs ^ ours)[:6]
            raise ConfigError(f"checkpoint {self.path}: it was written for another configuration (differing lines: "
                              f"{'; '.join(diff)}); resume with the run's own config, or start a new run")

    def restore(self, run) -> None:
        """Loads the solver state into a run built the same way (ConfigError if it is not); on
        MPI ranks each rank its own, on as many ranks as wrote it."""
        part = getattr(run, "partition", None)
        size, rank = (1, 0) if part is None else (part.size, part.rank)
        archives = self.ranks
        if len(archives) != size:
            raise ConfigError(f"checkpoint {self.path}: written by {len(archives)} MPI rank(s), resumed on {size}; "
                              f"resume on {len(archives)}")
        if archives[rank] is None:
            raise ValueError(f"checkpoint {self.path}: rank {rank}'s archive was not read (read(path, rank={rank}))")
        owner = self.state.get("partition")
        if part is not None and owner is not None and list(part.owner) != list(owner):
            run.migrate(np.asarray(owner, dtype=np.int32), before_load=True)  # the particles' ranks when it was written
        try:
            run.solver.load(archives[rank])
        except ValueError as e:
            raise ConfigError(f"checkpoint {self.path}: {e}") from None


def write(path, solver_state: bytes, state: dict, config_text: str, comm=None) -> Path:
    """Writes the checkpoint atomically (a reader never sees half a file). comm: the MPI ranks
    of a distributed run (collective; the file is at rank 0's path). With h5py's MPI build
    (Debian's python3-h5py-mpi, loaded under mpirun) every rank writes its own archive into the
    one file, in parallel (the `mpio` driver); without it rank 0 gathers the archives and writes
    them. Either way the file holds `solver` (rank 0), `solver_rank1`, ... and rank 0's state
    and configuration."""
    import h5py

    path = Path(path)
    if comm is not None and comm.Get_size() > 1 and h5py.get_config().mpi:
        return _write_parallel(path, solver_state, state, config_text, comm)
    tmp = _tmp(path)
    archives = [solver_state] if comm is None or comm.Get_size() == 1 else comm.gather(solver_state, root=0)
    if comm is not None and comm.Get_rank() != 0:
        comm.barrier()  # the file is complete when write returns, on every rank
        return path
    with h5py.File(tmp, "w") as f:
        _put_attrs(f, state, config_text, len(archives), "serial")
        for r, a in enumerate(archives):
            f.create_dataset(archive_name(r), data=np.frombuffer(a, dtype=np.uint8))
    os.replace(tmp, path)
    if comm is not None and comm.Get_size() > 1:
        comm.barrier()
    return path


def _tmp(path: Path) -> Path:
    return path.with_name(path.name + ".tmp")


def archive_name(rank: int) -> str:
    return "solver" if rank == 0 else f"solver_rank{rank}"


def _put_attrs(f, state: dict, config_text: str, ranks: int, io: str) -> None:
    f.attrs["format"] = FORMAT
    f.attrs["config"] = config_text
    f.attrs["config_sha256"] = config_digest(config_text)
    f.attrs["ranks"] = ranks
    f.attrs["io"] = io  # how it was written: "serial" (one writer) or "mpio" (every rank its archive)
    f.attrs["state"] = json.dumps(state, allow_nan=True)


def _write_parallel(path: Path, solver_state: bytes, state: dict, config_text: str, comm) -> Path:
    """Every rank writes its archive (independent I/O); the file's metadata (datasets and
    attributes) is created collectively, from rank 0's state and configuration."""
    import h5py

    rank, n = comm.Get_rank(), comm.Get_size()
    sizes = comm.allgather(len(solver_state))
    # rank 0's file: the other ranks of a run are handed their scratch folder's path, and an
    # MPI file opened under different names on the ranks hangs in MPI_File_open (Open MPI 4.1)
    path, state, config_text = comm.bcast((path, state, config_text) if rank == 0 else None, root=0)
    tmp = _tmp(path)
    with h5py.File(tmp, "w", driver="mpio", comm=comm) as f:
        _put_attrs(f, state, config_text, n, "mpio")
        sets = [f.create_dataset(archive_name(r), shape=(sizes[r],), dtype=np.uint8) for r in range(n)]
        if sizes[rank]:
            sets[rank][:] = np.frombuffer(solver_state, dtype=np.uint8)
    comm.barrier()  # every rank's archive is in the file
    if rank == 0:
        os.replace(tmp, path)
    comm.barrier()
    return path


def read(path, rank: int | None = None) -> Checkpoint:
    """The checkpoint at path. rank: the MPI rank that will restore it (loads that rank's archive
    only; the others stay None); None loads every rank's."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"checkpoint {path} not found (nothing to resume)")
    try:
        with h5py.File(path, "r") as f:
            fmt = f.attrs.get("format")
            if fmt != FORMAT:
                if isinstance(fmt, str) and fmt.startswith("fdem-checkpoint-"):
                    raise ConfigError(f"checkpoint {path} has the layout {fmt!r} of another fdem version; this one reads "
                                      f"{FORMAT!r}: resume it with the version that wrote it, or start the run again")
                raise ConfigError(f"checkpoint {path}: not an fdem checkpoint (format {fmt!r})")
            n = int(f.attrs.get("ranks", 1))
            ranks = [bytes(np.asarray(f[archive_name(r)], dtype=np.uint8).tobytes()) if rank is None or r == rank else None
                     for r in range(n)]
            state = json.loads(f.attrs["state"])
            config_text = str(f.attrs["config"])
    except (OSError, KeyError, ValueError) as e:
        raise ConfigError(f"checkpoint {path} is unreadable or incomplete ({type(e).__name__}: {e})") from None
    return Checkpoint(ranks=ranks, state=state, config_text=config_text, path=path)


@dataclass
class Policy:
    """When and where a run writes its checkpoints.

    path       the checkpoint file (rewritten each time, atomically)
    minutes    wall time between checkpoints inside a stage, taken at history rows (0: at every
               history row); a checkpoint is also written at every stage end, and kept there as
               <stem>.after-<stage>.h5 (a consolidated sample: several shearing runs start from it)
    config_text  the resolved configuration the run must be resumed with
    get_state / set_state  the experiment's own state (a JSON-able dict)
    keep       the checkpoints that later ones replaced, kept as <stem>.earlier-1<suffix> (the
               newest) ... <stem>.earlier-<keep><suffix> (0: none)
    """
    path: Path
    minutes: float
    config_text: str
    get_state: Callable[[], dict] = field(default=lambda: {})
    set_state: Callable[[dict], None] = field(default=lambda d: None)
    keep: int = 0

    def earlier_file(self, k: int) -> Path:
        p = Path(self.path)
        return p.with_name(f"{p.stem}.earlier-{k}{p.suffix}")

    def keep_earlier(self) -> None:
        """Before a checkpoint replaces the file: the earlier ones move down by one and the file
        gets a second name (a hard link: it stays whole while the new one is written)."""
        if self.keep <= 0 or not Path(self.path).exists():
            return
        for k in range(self.keep - 1, 0, -1):
            if self.earlier_file(k).exists():
                os.replace(self.earlier_file(k), self.earlier_file(k + 1))
        self.earlier_file(1).unlink(missing_ok=True)
        os.link(self.path, self.earlier_file(1))

    def stage_file(self, stage_name: str) -> Path:
        p = Path(self.path)
        return p.with_name(f"{p.stem}.after-{stage_name}{p.suffix}")


def jsonable_rows(rows: list[dict]) -> list[dict]:
    return [{k: (float(v) if isinstance(v, (float, np.floating)) else int(v) if isinstance(v, (int, np.integer)) else v)
             for k, v in r.items()} for r in rows]
