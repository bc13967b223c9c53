"""A follower pressure on a triangulated surface (the confining pressure of the triaxial test,
paper Sect. 4.2): a force term whose C++ side is fdem::loads::FollowerPressure
(loads/pressure.hpp: -(p/3) A n per vertex on the current geometry, its work booked into W).
Doc: docs/architecture.md ("A new force term: the follower pressure").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fdem import _kernels
from fdem.errors import ConfigError
from fdem.fem import dolfinx_backend
from fdem.physics.term import Term


def exterior_triangles(model, particles) -> np.ndarray:
    """(n, 3) node triples of the exterior faces of 4-node tets, oriented outward (the
    right-hand normal points out of the body)."""
    from fdem.physics.contact import exterior_faces

    if model.layout.degree != 1:
        raise ConfigError("pressure: a surface of 10-node tets needs its load on the mid-side nodes; use 4-node tets")
    cells, faces = exterior_faces(dolfinx_backend.cell_vertices(particles.mesh), np.asarray(particles.particle_of_cell))
    cn = model.layout.cell_nodes
    X = model.layout.X
    opposite = cn[cells, faces]
    keep = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])[faces]
    tri = np.take_along_axis(cn[cells], keep, axis=1)
    n = np.cross(X[tri[:, 1]] - X[tri[:, 0]], X[tri[:, 2]] - X[tri[:, 0]])
    inward = np.einsum("ij,ij->i", n, X[opposite] - X[tri[:, 0]]) > 0
    tri[inward] = tri[inward][:, [0, 2, 1]]
    return np.ascontiguousarray(tri, dtype=np.int32)


@dataclass(eq=False)
class PressureLoad(Term):
    """A uniform follower pressure p(t) on the triangles `triangles` of a node layout with
    reference positions X, rising smoothly from 0 to `pressure` over `ramp` seconds from
    `t_start`. History: the pressure, its work, the enclosed volume (of a closed surface)."""
    triangles: np.ndarray
    X: np.ndarray
    pressure: float
    ramp: float = 0.0
    t_start: float = 0.0
    name: str = "pressure"
    # The load is p x area_factor on the triangles: p on a surface area_factor times theirs (the
    # membrane's inner face, which the sample touches, when the triangles are its mid-surface).
    area_factor: float = 1.0
    shared = True  # MPI ranks: it acts on the membrane, which every rank has

    def __post_init__(self):
        if not np.isfinite(self.pressure):
            raise ConfigError(f"pressure: must be finite, got {self.pressure}")
        try:
            self.kernel = _kernels.loads.FollowerPressure(np.ascontiguousarray(self.triangles, dtype=np.int32),
                                                          np.ascontiguousarray(self.X, dtype=float), float(self.area_factor))
        except ValueError as e:
            raise ConfigError(str(e)) from None
        self.set(self.pressure, self.ramp, self.t_start, p_from=0.0)

    def set(self, pressure: float, ramp: float, t_start: float, p_from: float | None = None) -> None:
        """A new target: from the current value (or p_from) to `pressure` over `ramp` from t_start."""
        start = self.kernel.pressure(t_start) if p_from is None else p_from
        self.kernel.set_ramp(t_start, start, pressure, ramp)
        self.pressure = pressure

    def volume(self, x: np.ndarray) -> float:
        return float(self.kernel.volume(np.ascontiguousarray(x)))

    def columns(self, run, e: dict) -> dict:
        return {f"{self.name}_Pa": self.kernel.current_pressure, f"W_{self.name}_J": self.energy()["work"],
                f"V_{self.name}_m3": self.volume(run.solver.x)}

    def summary(self, run, rows: list[dict]) -> dict:
        return {f"W_{self.name}_J": rows[-1][f"W_{self.name}_J"]}

    def describe(self) -> str:
        return f"pressure {self.pressure:.3e} Pa on {self.kernel.n_triangles} triangles"
