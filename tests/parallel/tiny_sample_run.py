"""Short breakable runs of the committed tiny sample (19 particles), on as many MPI ranks as the
script is started with: the particles split over the ranks (fdem.parallel).

    mpirun -n N python tiny_sample_run.py OUT.npz press|collide [steps]

press    between two platens, the top one moving down at 3 m/s, strong gravity: contact across
         the ranks, CIEs damaged and removed; then two steps more, the rebalance's work estimate
         (per term and in all), and on ranks the rebalance
collide  no platens, no gravity: every node starts towards the sample's centre of mass at
         speed proportional to its distance; the total momentum stays what it was (zero)
restart  press for `steps`, checkpoint (one file, every rank's state), press `steps` more; a
         second run built the same way restores the checkpoint and presses `steps`: OUT.npz
         then holds both end states
migrate  press, and every `steps`/3 steps every particle moves to the next rank (Run.migrate,
         as the run's migration action does), with its nodes, CIE damage and contact springs
restart-migrated  as restart, the particles moved to the next rank before the checkpoint: the
         restored run (built with the first split) takes the split the checkpoint was written on
sets     pressed by prescribed node sets instead of platens (`[boundary]`: the nodes within 3 mm
         of the bottom held, those within 3 mm of the top moving down at 3 m/s)
press-local  as press, each rank holding only its own particles (fdem.parallel.local_model: split
         before meshing, each rank meshing its part; the other rank's contact elements near them
         come as ghost copies at every search)
press-p2, press-local-p2  press, and press-local, with ten-node tets (contact on their 8 sub-tets)
press-some, press-local-some  press, and press-local, with only particles 1, 11 and 12 breakable
         (particles of no CIE merged: a continuous layout inside them; a rank's model may hold no
         CIE) and the time step estimated (time.dt = 0: the Lanczos estimate over the ranks)
migrate-renumbered  as migrate, the ranks naming the nodes and contact elements they exchange
         by other numbers than the model's (3 n + 1, 2 e + 5: as models of some of the particles
         would), the same on every rank

Rank 0 writes OUT.npz: the history, the final node positions (the whole model, gathered), the
total momentum at every history row, the ghost nodes of rank 0. Used by
tests/parallel/test_distributed_run.py."""

import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fdem import config
from fdem.experiments.explicit_run import BREAKAGE
from fdem.physics.platens import PLATEN
from fdem.run.driver import Run
from fdem.run.stages import Stage
from fdem.samples import sample as sample_mod

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "tiny_sample"


def build(mode: str, comm, own: bool = False, extra: tuple = (), order: int = 1) -> Run:
    sets = [f"mesh.order={order}", "contact.enabled=true", "cohesive.ft_mean=0.1e6", "cohesive.ft_cov=0.3", "cohesive.GIc=1",
            "cohesive.GIIc=5", "time.dt=1.5e-8", "run.threads=1", "output.field_interval=-1", *extra]
    if mode == "press":
        sets.append("loading.gravity=[0, 0, -2e5]")
    cfg = config.load(BREAKAGE, None, sets)
    cfg["boundary"] = {}
    cfg["platens"] = {}
    if mode == "sets":
        held = {"depth": 3e-3, "components": "xyz", "until": float("inf")}
        cfg["boundary"] = {"bottom": {**held, "select": "z_min", "velocity": [0.0, 0.0, 0.0]},
                           "top": {**held, "select": "z_max", "velocity": [0.0, 0.0, -3.0]}}
    if mode == "press":
        cfg["platens"] = {"bottom": {**PLATEN.defaults(), "at": "z_min"},
                          "top": {**PLATEN.defaults(), "at": "z_max", "velocity": [0.0, 0.0, -3.0]}}
    sample = sample_mod.load(SAMPLE)
    if own:  # each rank its own particles only
        from fdem.parallel.blocks import ParticleShare
        from fdem.parallel.local_model import split_sample

        owner = split_sample(sample, comm.Get_size(), 0.5, h_relative=True)
        ids = np.flatnonzero(owner == comm.Get_rank())
        particles = sample.mesh(0.5, order=order, h_relative=True, ids=ids)
        return Run.from_config(cfg, particles=particles, name="tiny", comm=comm, share=ParticleShare(owner, comm))
    particles = sample.mesh(0.5, order=order, h_relative=True)
    return Run.from_config(cfg, particles=particles, name="tiny", comm=comm)


def next_rank(run: Run) -> np.ndarray:
    return ((run.partition.owner + 1) % run.partition.size).astype(np.int32)


def restart(out: str, steps: int, comm, migrated: bool = False) -> None:
    from fdem.run import checkpoint as ckpt

    a = build("press", comm)
    a.solver.advance(steps)
    if migrated:
        a.migrate(next_rank(a))
        a.solver.advance(steps)
    path = Path(out).with_suffix(".h5")
    # as in a run: the other ranks hand over their scratch folder's path; the file is rank 0's
    given = path if comm.Get_rank() == 0 else path.with_name(f"scratch-rank{comm.Get_rank()}.h5")
    ckpt.write(given, a.solver.save(), {"note": "test", "partition": a.partition.owner.tolist()}, "config", comm=comm)
    assert not given.exists() or comm.Get_rank() == 0
    a.solver.advance(steps)
    xa, ea = a.positions(), a.energies()
    b = build("press", comm)
    ck = ckpt.read(path, rank=comm.Get_rank())  # this rank's archive only
    ck.restore(b)
    b.solver.advance(steps)
    xb, eb = b.positions(), b.energies()
    broken = np.array([a.broken_cie().sum(), b.broken_cie().sum()])  # collective: every rank
    if comm.Get_rank() == 0:
        keys = sorted(k for k in ea if k != "terms")
        import h5py

        with h5py.File(path, "r") as f:
            io = str(f.attrs["io"])
        np.savez(out, xa=xa, xb=xb, ea=np.array([ea[k] for k in keys]), eb=np.array([eb[k] for k in keys]), broken=broken,
                 io=io, h5py_mpi=h5py.get_config().mpi, read=np.array([a is not None for a in ck.ranks]),
                 owner_a=a.partition.owner, owner_b=b.partition.owner)


def main(out: str, mode: str, steps: int) -> None:
    comm = MPI.COMM_WORLD
    if mode in ("restart", "restart-migrated"):
        return restart(out, steps, comm, migrated=mode == "restart-migrated")
    own = mode.startswith("press-local")
    # "-some": 3 breakable particles of the 19 (a rank's model may hold none), the step estimated (time.dt = 0)
    extra = ('cohesive.breakable="1,11,12"', "time.dt=0") if mode.endswith("-some") else ("time.dt=9e-9",) if mode.endswith("-p2") else ()
    run = build("press" if mode.startswith(("migrate", "press")) else mode, comm, own, extra, order=2 if mode.endswith("-p2") else 1)
    owners = []
    if mode == "migrate-renumbered" and run.partition is not None:
        d = run.contact.driver
        d.set_global_numbers(3 * np.arange(d.n_nodes, dtype=np.int32) + 1, 2 * np.arange(d.n_elements, dtype=np.int32) + 5)
    if mode.startswith("migrate"):  # the run's migration action (one process: its searches), every particle moving
        run.migrate_every = max(steps // 3, 1)
        if run.partition is not None:
            run.rebalance = lambda: (owners.append(run.partition.owner.copy()), run.migrate(next_rank(run)))
    particles = run.particles
    m = run.model.mass
    if mode == "collide":
        X = run.model.layout.X
        c = (m[:, None] * X).sum(axis=0) / m.sum()
        run.solver.set_velocity(np.ascontiguousarray(-200.0 * (X - c)))  # 2 m/s at 1 cm
        run.solver.initialise()
    momentum = []

    def observe(r, row):
        mine = r.partition.owned_nodes if r.partition is not None else np.ones(len(m), dtype=bool)
        v = r.solver.v
        p = r.sum(np.concatenate([(m[mine, None] * v[mine]).sum(axis=0), [(m[mine] * np.linalg.norm(v[mine], axis=1)).sum()]]))
        momentum.append(p)

    rows = []
    run.run(Path(out).with_suffix(".dir"), [Stage("run", steps=steps)], history_every=max(steps // 10, 1), field_every=0,
            observers=[lambda r, row: rows.append(row), observe], progress=False)
    x = np.array(run.positions())  # a copy: one process may hand out the solver's own array
    held = np.array(comm.allgather((run.particles.n_particles, run.model.n_cells)))  # what each rank's model holds
    owner = run.partition.owner.copy() if run.partition is not None else np.zeros(particles.n_particles, dtype=np.int32)
    work = {}
    if mode == "press":  # the rebalance's work estimate (fdem.parallel.migration.work_weights) two steps on
        from fdem.parallel import migration
        from fdem.parallel.partition import coordinate_bisection

        d = run.contact.driver
        run.solver.advance(1)  # its forces were those of the run's last step: the first update is in the next
        e0 = d.stats()["exact_tests"]
        run.solver.advance(1)
        st = d.stats()
        work = {f"work_{t.name}": run.sum(w) for t in run.terms if (w := t.particle_work(run)) is not None}
        work["work_total"] = migration.work_weights(run)
        pc = np.asarray(run.particles.particle_of_cell)
        el = np.asarray(d.pairs())  # one process: every couple, each element its cell (P1)
        one_particle = np.sum((np.asarray(d.pair_work_flags()) & 2 > 0) & (pc[el[:, 0]] == pc[el[:, 1]]))
        work["work_counts"] = run.sum(np.array([st["exact_tests"] - e0, st["pairs"], st["touching"], one_particle], dtype=float))
        if run.partition is not None:
            axes = dict(run.partition.axes)
            work["by_work"] = coordinate_bisection(migration.centroids(run), work["work_total"], run.partition.size, dict(axes))
            work["by_tets"] = migration.bisection(run, None, run.partition.size, dict(axes))
            run.rebalance()
            work["after_rebalance"] = run.partition.owner.copy()
    refused = ""
    if mode == "press-local":  # such a run cannot migrate yet: one message
        from fdem.errors import ConfigError

        try:
            run.migrate(next_rank(run))
        except ConfigError as e:
            refused = str(e)
    if comm.Get_rank() == 0:
        keys = sorted(rows[0])
        np.savez(out, keys=np.array(keys), dt=np.array([run.dt]), omega2=np.array([run.step_estimate.omega2]), history=np.array([[float(r[k]) for k in keys] for r in rows]), x=x,
                 momentum=np.array(momentum), ghosts=np.array([run.contact.driver.n_ghost_nodes, run.contact.driver.n_ghost_elements]),
                 owners=np.array(owners + [run.partition.owner] if run.partition is not None else []),
                 migrations=np.array([run.migrations]), held=held, refused=np.array(refused),
                 owner=owner, **work)


if __name__ == "__main__":
    from fdem.parallel.partition import abort_on_error

    with abort_on_error(MPI.COMM_WORLD):  # a failing rank ends the job (the others would wait for it)
        main(sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 1500)
