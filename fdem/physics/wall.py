"""A rigid, frictionless cylindrical wall around the sample during its preparation (paper
Sect. 4.1: compaction inside a cylinder): a force term on the particles' surface nodes, C++
fdem::contact::CylinderWall (contact/cylinder_wall.hpp). History: the wall's radial reaction and
the mean pressure it carries over the height of the particles."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fdem import _kernels
from fdem.errors import ConfigError
from fdem.physics.term import Term


def surface_node_areas(X: np.ndarray, triangles: np.ndarray, n_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """The nodes of a triangulated surface and their tributary areas (A/3 of every triangle)."""
    a = 0.5 * np.linalg.norm(np.cross(X[triangles[:, 1]] - X[triangles[:, 0]], X[triangles[:, 2]] - X[triangles[:, 0]]), axis=1)
    area = np.zeros(n_nodes)
    for k in range(3):
        np.add.at(area, triangles[:, k], a / 3.0)
    nodes = np.flatnonzero(area > 0).astype(np.int32)
    return nodes, area[nodes]


@dataclass(eq=False)
class CylinderWall(Term):
    """The wall of radius `radius` [m] around the vertical axis through `center` (x, y) with a
    penalty `penalty` [Pa/m] per unit tributary area of the surface nodes `triangles` of a layout
    with reference positions X."""
    triangles: np.ndarray
    X: np.ndarray
    radius: float
    penalty: float
    center: tuple = (0.0, 0.0)
    name: str = "wall"
    whole: np.ndarray | None = None  # an MPI rank's wall: the surface of all the particles (migrate)

    def __post_init__(self):
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ConfigError(f"wall: the radius must be positive, got {self.radius}")
        nodes, area = surface_node_areas(self.X, np.asarray(self.triangles), len(self.X))
        self.kernel = _kernels.contact.CylinderWall(nodes, area, len(self.X), float(self.center[0]), float(self.center[1]),
                                                    float(self.radius), float(self.penalty))

    def distribute(self, partition) -> "CylinderWall":
        """The wall against the surface of this rank's particles."""
        from dataclasses import replace

        tri = np.asarray(self.triangles if self.whole is None else self.whole)
        return replace(self, triangles=np.ascontiguousarray(tri[partition.owned_nodes[tri].all(axis=1)]), whole=tri)

    def migrate(self, run, old, new) -> "CylinderWall":
        """The wall against this rank's particles after a migration (it keeps no state between
        steps: its forces are computed anew at the next one)."""
        return self.distribute(new)

    def columns(self, run, e: dict) -> dict:
        x = run.positions()
        height = max(float(np.ptp(x[:, 2])), 1e-300)
        F, stored = run.sum(np.array([self.kernel.radial_force, self.energy()["stored"]]))  # a rank's share, summed
        return {"wall_radial_force_N": float(F), "wall_pressure_Pa": float(F) / (2 * math.pi * self.radius * height),
                "Es_wall_J": float(stored)}

    def describe(self) -> str:
        return f"cylinder wall R = {self.radius * 1e3:.1f} mm"
