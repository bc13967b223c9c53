"""The contact time-step bound against a pulverised grain (docs/contact.md Sect. 12): a cube of
loose Kuhn tets (each tet its own particle; interior vertex stars of 24 tets) in a box of six
platens, the top one pressing it to 2 % at a strain rate, run at a multiple of the
contact-aware stable step; prints the energy balance and the fastest node every 0.1 %.

    python -m fdem.tools.loose_tets DT_FACTOR [N_CUBES_PER_EDGE] [STRAIN_RATE] [MU]

Measured 2026-12-17 (N = 3, 162 tets, 20 1/s, mu = 0.5): residual within 1.6e-2 of W at 0.8-1.5,
blow-up at 2 (also with mu = 0)."""

import sys

import numpy as np

from fdem.geometry import meshing
from fdem.physics import bulk as model
from fdem.physics import contact
from fdem.physics.contact import CONTACT
from fdem.physics.platens import PLATEN
from fdem.tools.bench import CUBE_CORNERS, KUHN_TETS

MATERIAL = {"law": "neo-hookean", "E": 40e9, "nu": 0.2, "rho": 2700.0}  # the grains' defaults
EDGE = 0.008  # sub-cube edge [m]: the demo triaxial's h


def kuhn_cube(n: int, a: float, jitter: float = 0.05, seed: int = 1):
    """Points and cells of n^3 cubes of edge a, 6 Kuhn tets each (fdem.tools.bench.KUHN_TETS);
    interior points moved by up to jitter x a so that the tets are not all alike."""
    g = np.arange(n + 1)
    P = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T * a
    idx = lambda i, j, k: (i * (n + 1) + j) * (n + 1) + k
    cells = [[idx(*(np.array(c0) + CUBE_CORNERS[v])) for v in tet] for c0 in np.ndindex(n, n, n) for tet in KUHN_TETS]
    inner = np.all((P > 0) & (P < n * a), axis=1)
    P = P + np.random.default_rng(seed).uniform(-jitter, jitter, P.shape) * a * inner[:, None]
    return P, np.array(cells)


def main(argv) -> int:
    try:
        if not 1 <= len(argv) <= 4:
            raise ValueError("give 1 to 4 arguments")
        f = float(argv[0])
        n = int(argv[1]) if len(argv) > 1 else 3
        rate = float(argv[2]) if len(argv) > 2 else 20.0
        mu = float(argv[3]) if len(argv) > 3 else 0.5
        if not (f > 0 and n >= 1 and rate > 0 and mu >= 0):
            raise ValueError("DT_FACTOR and STRAIN_RATE must be > 0, N_CUBES_PER_EDGE >= 1, MU >= 0")
    except ValueError as e:
        print(f"usage: python -m fdem.tools.loose_tets DT_FACTOR [N_CUBES_PER_EDGE] [STRAIN_RATE] [MU]: {e}", file=sys.stderr)
        return 2
    P, cells = kuhn_cube(n, EDGE)
    pm = meshing.from_arrays(P, cells, np.arange(len(cells)))
    bm = model.build_bulk_model(pm, 1, MATERIAL, broken=True)
    fr = {"particle_particle": mu, "particle_platen": mu, "broken_interface": mu}
    walls = {name: {**PLATEN.defaults(), "at": name.replace("0", "_min").replace("1", "_max")} for name in ("x0", "x1", "y0", "y1")}
    pl = {"bottom": {**PLATEN.defaults(), "at": "z_min"},
          "top": {**PLATEN.defaults(), "at": "z_max", "velocity": [0.0, 0.0, -rate * n * EDGE]}, **walls}
    cm = contact.build_contact(bm, pm, {**CONTACT.defaults(), "enabled": True, "friction": fr}, pl)
    dt_c = bm.stable_time_step(contact=cm)
    s = model.make_solver(bm, f * dt_c, contact=cm)
    s.initialise()
    steps = int(0.02 / rate / s.dt)
    print(f"{len(cells)} loose tets, contact-aware stable step {dt_c:.3e} s (bulk alone {bm.stable_time_step():.3e} s), "
          f"dt = {f} x that, {steps} steps to 2 %", flush=True)
    for _ in range(20):
        try:
            s.advance(max(1, steps // 20))
        except RuntimeError as e:
            print(f"unstable: {e}")
            return 1
        e = s.energies()
        res = e["W"] + e["E0"] - e["Es"] - e["Ek"] - e["Ef"] - e["Ed"]
        print(f"eps {s.time * rate * 100:6.3f} %  W {e['W']:.3e} J  Es {e['Es']:.3e}  Ek {e['Ek']:.3e}  Ef {e['Ef']:.3e}  "
              f"residual/W {res / max(abs(e['W']), 1e-30):+.2e}  max |v| {np.abs(np.asarray(s.v)).max():.2e} m/s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
