"""The generic explicit run (`fdem elastic`, `fdem breakage`, `fdem contact`): a particle mesh,
the bulk, optionally cohesive elements and contact with rigid platens, node sets with
prescribed velocities, gravity, for a given duration. The three commands are presets of one
schema: `breakage` switches the cohesive elements on, `contact` the contact with two platens
(the single-particle crushing set-up of Sect. 3, without the crushing test's protocol).
"""

from __future__ import annotations

from fdem import config
from fdem.config.params import NamedTable, Schema
from fdem.geometry.meshing import MESH
from fdem.physics.bulk import MATERIAL
from fdem.physics.cohesive import COHESIVE
from fdem.physics.contact import CONTACT
from fdem.physics.platens import PLATEN, PLATENS
from fdem.run.driver import DAMPING, LOADING, OUTPUT, RUN, TIME, Run, intervals
from fdem.run.node_sets import boundary_table
from fdem.run.stages import Stage

_DEMO_SETS = {
    "bottom": {"select": "z_min", "depth": 2e-3},
    "top": {"select": "z_max", "depth": 2e-3, "velocity": [0.0, 0.0, -0.5], "until": 3e-4},
}
WHY_DEMO = "chosen: the demo runs in seconds and shows loading, release and free vibration"

ELASTIC = Schema({
    "mesh": MESH, "material": MATERIAL, "time": TIME, "damping": DAMPING, "cohesive": COHESIVE, "contact": CONTACT,
    "loading": LOADING, "boundary": boundary_table(_DEMO_SETS), "platens": PLATENS, "output": OUTPUT, "run": RUN,
})
BREAKAGE = ELASTIC.replace(cohesive=COHESIVE.with_defaults("fdem breakage: the cohesive elements on", enabled=True),
                           mesh=MESH.with_defaults("fdem breakage: CIEs need the broken layout", layout="broken"))
_TWO_PLATENS = {"bottom": {**PLATEN.defaults(), "at": "z_min"},
                "top": {**PLATEN.defaults(), "at": "z_max", "velocity": [0.0, 0.0, -0.5]}}
CONTACT_RUN = ELASTIC.replace(contact=CONTACT.with_defaults("fdem contact: contact on", enabled=True),
                              boundary=boundary_table({}),
                              platens=NamedTable(PLATEN, PLATENS.doc, _TWO_PLATENS))

COMMANDS = {
    "elastic": (ELASTIC, "explicit finite-strain elastic run (the bulk engine)"),
    "breakage": (BREAKAGE, "explicit run with cohesive interface elements (breakable particles)"),
    "contact": (CONTACT_RUN, "explicit run with contact and rigid platens (single-particle crushing set-up)"),
}


SCHEMAS = {name: schema for name, (schema, _) in COMMANDS.items()}


def run(cfg: dict, out_dir, command: str = "elastic", progress: bool | None = None) -> dict:
    """One generic run of a configuration; writes the run folder, returns the summary."""
    r = Run.from_config(cfg, name=command)
    return execute(r, cfg, out_dir, command, progress)


def execute(r: Run, cfg: dict, out_dir, command: str, progress: bool | None = None) -> dict:
    T = cfg["time"]["duration"]
    hist_every, field_every = intervals(T, cfg["output"], r.dt)
    return r.run(out_dir, [Stage("run", duration=T)], hist_every, field_every, progress=progress,
                 config_text=config.dumps(cfg), command=command)


def add_parser(sub, common) -> None:
    for name, (schema, text) in COMMANDS.items():
        p = sub.add_parser(name, help=text)
        common(p, f"results/{name}")
        p.set_defaults(func=_command, schema=schema, mpi=True)  # the particles split over the ranks


def _command(args) -> int:
    from fdem.cli import report_energies

    from mpi4py import MPI

    from fdem.parallel.partition import abort_on_error

    cfg = config.load(args.schema, args.config, args.set, args.seed)
    comm = MPI.COMM_WORLD  # under mpirun -n N: the particles split over the N ranks (fdem.parallel)
    with abort_on_error(comm):
        r = Run.from_config(cfg, name=args.command, comm=comm)
        talk = comm.Get_rank() == 0
        if talk:
            print(f"fdem {args.command}: {r.describe()}" + (f", {comm.Get_size()} MPI ranks" if comm.Get_size() > 1 else ""))
        s = execute(r, cfg, args.out, args.command, progress=False if args.no_progress or not talk else None)
    if talk:
        print(report_energies(s))
        print(f"output: {args.out}/ (summary.json, history.csv, config.toml, energy.png, fields.pvd)")
    return 0
