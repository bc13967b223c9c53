"""A generic campaign: a table of jobs (a configuration each, e.g. override table x seeds), each
run in its own folder, split statically round-robin over the MPI ranks (job j on rank j %
size), resumable (a job whose folder holds summary.json of the same job is read back, not
rerun), with failed jobs recorded instead of ending the campaign. Analyses (the Weibull fit of
`fdem weibull`, the triaxial series) work on the records rank 0 gets back.

    jobs = [Job(name="d060.0mm/run_0000", cfg=cfg0, key={"seed": 0}), ...]
    records = run_jobs(jobs, out_dir, run_one, base_cfg)   # rank 0: all records; others: []
"""

from __future__ import annotations

import copy
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from fdem import config
from fdem.errors import ConfigError, FdemError

# Keys that do not change a run's result: a resumed campaign may differ in them.
RESUME_IGNORED = {("run", "threads"), ("output", "progress")}


class SingleRank:
    """Stand-in for an mpi4py communicator when mpi4py is missing: one rank."""

    rank, size = 0, 1

    def Get_rank(self) -> int:
        return 0

    def Get_size(self) -> int:
        return 1

    def barrier(self) -> None:
        pass

    def bcast(self, obj: Any, root: int = 0) -> Any:
        return obj

    def gather(self, obj: Any, root: int = 0) -> list:
        return [obj]

    def Abort(self, errorcode: int = 1) -> None:
        raise SystemExit(errorcode)


def default_comm():
    """mpi4py's COMM_WORLD if mpi4py is importable, else a single-rank stand-in."""
    try:
        from mpi4py import MPI
    except ImportError:
        return SingleRank()
    return MPI.COMM_WORLD


def atomic_text(path: Path, text: str) -> None:
    """temp file + rename: an interrupted write never leaves a half-written file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def config_mismatch(stored_toml: str, base_cfg: dict) -> list[str]:
    """Dotted keys in which a stored campaign config differs from base_cfg (run.threads and
    output.progress ignored: they do not change the results)."""
    return config.differing_keys(stored_toml, config.dumps(base_cfg), RESUME_IGNORED)  # same normalisation as the stored file


@dataclass
class Job:
    """One run of a campaign: its folder (relative to the campaign's), its configuration, and
    the key that identifies it (stored with the result; a folder with another key is rerun)."""
    name: str
    cfg: dict
    key: dict = field(default_factory=dict)


def prepare(out_dir: Path, base_cfg: dict, comm, describe: str = "", log: Callable = print) -> None:
    """Rank 0: the campaign folder and its config.toml; a stored config of other settings
    refuses the resume (ConfigError on every rank)."""
    problem = None
    if comm.Get_rank() == 0:
        out_dir.mkdir(parents=True, exist_ok=True)
        stored = out_dir / "config.toml"
        if stored.is_file():  # resuming: the finished runs must come from the same settings
            diff = config_mismatch(stored.read_text(), base_cfg)
            if diff:
                problem = (f"{stored} holds a campaign with other settings ({', '.join(diff)}); resuming would mix "
                           "runs of different configurations: choose another --out or delete that folder")
        if problem is None:
            atomic_text(stored, config.dumps(base_cfg))
            if describe:
                log(describe)
    problem = comm.bcast(problem, root=0)  # every rank stops on the same error
    if problem:
        raise ConfigError(problem)


def one_thread_per_rank(cfg: dict, size: int) -> dict:
    """run.threads = 0 ("all cores") on every rank would oversubscribe the machine: 1 per rank."""
    if size > 1 and cfg.get("run", {}).get("threads", 1) == 0:
        cfg = copy.deepcopy(cfg)
        cfg["run"]["threads"] = 1
    return cfg


def run_job(job: Job, out_dir: Path, run_one: Callable, progress: bool | None, size: int = 1) -> dict:
    """One job: read back if its folder holds the summary of the same job, else run it;
    FdemError -> a failed record. Record: {"name", "key", "status": ok|error, "summary" |
    "error", "resumed"}."""
    folder = out_dir / job.name
    rec: dict[str, Any] = {"name": job.name, "key": job.key}
    summary_path = folder / "summary.json"
    if summary_path.is_file():
        summary = json.loads(summary_path.read_text())
        if all(summary.get(k, v) == v for k, v in job.key.items()):
            return {**rec, "status": "ok", "summary": summary, "resumed": True}
        rec["stale"] = {k: summary.get(k) for k in job.key}  # a stale folder of another job: never count it
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "error.txt").unlink(missing_ok=True)  # this attempt's outcome only
    try:
        summary = run_one(one_thread_per_rank(job.cfg, size), folder, progress)
    except FdemError as e:
        if not (folder / "error.txt").exists():
            (folder / "error.txt").write_text(f"{type(e).__name__}: {e}\n")
        return {**rec, "status": "error", "error": f"{type(e).__name__}: {e}"}
    return {**rec, "status": "ok", "summary": summary, "resumed": False}


def run_jobs(jobs: list[Job], out_dir: Path, run_one: Callable, comm=None, progress: bool | None = False,
             on_record: Callable | None = None) -> list[dict]:
    """Runs the jobs (job j on rank j % size), returns all records (in job order) on rank 0 and
    [] on the others. on_record(rank, job, record) is called after each job (logging). An
    exception on one rank aborts the whole MPI job (the others would wait forever)."""
    comm = comm if comm is not None else default_comm()
    rank, size = comm.Get_rank(), comm.Get_size()
    mine = [(j, job) for j, job in enumerate(jobs) if j % size == rank]
    records = []
    try:
        for j, job in mine:
            rec = run_job(job, out_dir, run_one, progress if size == 1 else False, size)
            rec["index"] = j
            if on_record is not None:
                on_record(rank, job, rec)
            records.append(rec)
    except BaseException as e:
        if size > 1:
            print(f"[rank {rank}] campaign aborted: {type(e).__name__}: {e}", flush=True)
            comm.Abort(1)
        raise
    comm.barrier()
    gathered = comm.gather(records, root=0)
    if rank != 0:
        return []
    return sorted((r for part in gathered for r in part), key=lambda r: r["index"])
