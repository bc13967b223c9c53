"""The `fdem` command (also `python -m fdem`): one subcommand per experiment, campaign and tool,
each registered by its own module (``add_parser``), with TOML configs, `--set
section.key=value` overrides, `--out DIR` and `--seed`. Bad input gives one clear message and
exit code 2; an unstable run exit code 3."""

from __future__ import annotations

import argparse
import os
import sys

from fdem.errors import ConfigError, FdemError, InstabilityError


def common_options(p: argparse.ArgumentParser, out_default: str) -> None:
    p.add_argument("config", nargs="?", help="TOML configuration file (defaults apply without one)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value (TOML syntax), repeatable")
    p.add_argument("--out", default=out_default, help=f"output folder (default {out_default})")
    p.add_argument("--seed", type=int, default=None, help="random seed (run.seed)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar: a status line every 10 minutes instead (logs)")


def report_energies(s: dict) -> str:
    """One line on the energies of a finished run (the terms that the run has)."""
    terms = [f"W = {s['W_J']:.4e} J", f"Es = {s['Es_J']:.4e} J", f"Ek = {s['Ek_J']:.4e} J"]
    terms += [f"{k[:-2]} = {s[k]:.4e} J" for k in ("Ed_J", "Ef_J") if k in s]
    if "broken_cie" in s:
        terms.append(f"broken CIEs {s['broken_cie']} ({100 * s['broken_fraction']:.2f} %)")
    terms += [f"platen {k[len('platen_'):-len('_max_normal_force_N')]}: max normal force {v:.4e} N" for k, v in s.items()
              if k.startswith("platen_") and k.endswith("_max_normal_force_N")]
    return (f"done: {s['steps']} steps in {s['wall_s']:.1f} s; " + ", ".join(terms)
            + f"; energy residual {s['energy_residual']:.2e} (max {s['energy_residual_max']:.2e})")


def modules():
    """The modules that register subcommands, in the order of the help text."""
    from fdem.campaigns import triaxial_series, weibull_campaign
    from fdem.experiments import ALL
    from fdem.tools import bench, bench_ranks, triaxial_plot

    return [*ALL, weibull_campaign, triaxial_series, triaxial_plot, bench, bench_ranks]


def build_parser() -> argparse.ArgumentParser:
    """The `fdem` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="fdem", description="Combined finite-discrete element method for breakable granular materials")
    sub = parser.add_subparsers(dest="command", required=True)
    for m in modules():
        m.add_parser(sub, common_options)
    return parser


def commands_with_out() -> list[str]:
    """The subcommands that write an output folder (--out)."""
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(name for name, p in sub.choices.items() if any("--out" in a.option_strings for a in p._actions))


def mpi_world_size() -> int:
    """The number of MPI ranks this process was started among (1 outside mpirun), from the
    launcher's environment (no MPI call)."""
    for k in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"):
        if os.environ.get(k, "").isdigit():
            return int(os.environ[k])
    return 1


def mpi_world_rank() -> int:
    """This process's rank among the launcher's (0 outside mpirun), from its environment."""
    for k in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK"):
        if os.environ.get(k, "").isdigit():
            return int(os.environ[k])
    return 0


def _error(text: str) -> None:
    """One message per job: the errors that reach main under mpirun are the same on every rank
    (bad input found before the run; a failure during it ends the job in abort_on_error, which
    names its rank), so rank 0 says it."""
    if mpi_world_rank() == 0:
        print(text, file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    ranks = mpi_world_size()
    if ranks > 1 and not getattr(args, "mpi", False):
        _error(f"fdem: error: `fdem {args.command}` runs as one process: under mpirun -n {ranks} every rank would run it "
               f"whole (on several ranks: fdem elastic, breakage, contact, sample, triaxial, weibull, triaxial-series; docs/parallel.md)")
        return 2
    try:
        if getattr(args, "out", None):  # before any work: a bad --out is bad input
            from fdem.run.output import check_out_dir

            check_out_dir(args.out)
        return args.func(args)
    except ConfigError as e:
        _error(f"fdem: error: {e}")
        return 2
    except InstabilityError as e:
        _error(f"fdem: run stopped: {e}")
        return 3
    except FdemError as e:
        _error(f"fdem: error: {e}")
        return 1


if __name__ == "__main__":
    sys.exit(main())
