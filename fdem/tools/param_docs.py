"""Writes docs/parameters.md from the parameter declarations (fdem.config.params): every
section once, then what each command changes. `python -m fdem.tools.param_docs > docs/parameters.md`;
a test keeps the committed file equal to the output."""

from __future__ import annotations

import sys

from fdem.config.params import markdown


def sections() -> dict:
    """The declared sections, in the order of the docs."""
    from fdem.geometry.meshing import MESH
    from fdem.physics.bulk import MATERIAL
    from fdem.physics.cohesive import COHESIVE
    from fdem.physics.contact import CONTACT
    from fdem.physics.membrane import MEMBRANE
    from fdem.physics.platens import PLATENS
    from fdem.run.driver import DAMPING, LOADING, OUTPUT, RUN, TIME
    from fdem.run.node_sets import boundary_table

    return {"mesh": MESH, "material": MATERIAL, "cohesive": COHESIVE, "contact": CONTACT, "platens": PLATENS,
            "membrane": MEMBRANE, "time": TIME, "damping": DAMPING, "loading": LOADING, "boundary": boundary_table(), "output": OUTPUT,
            "run": RUN}


def schemas() -> dict:
    """Every command's schema."""
    from fdem.campaigns import triaxial_series
    from fdem.experiments import ALL

    out = {}
    for m in (*ALL, triaxial_series):
        out.update(m.SCHEMAS)
    return out


def text() -> str:
    return markdown("Parameters: defaults, units, ranges and sources", schemas(), sections())


if __name__ == "__main__":
    sys.stdout.write(text())
