"""A granular sample: the packed geometry, independent of any mesh (docs/sample.md).

A sample is its convex hulls (body frame) and one rigid placement per particle, x = R X + t,
inside a cylinder of radius R about the z axis between z = 0 and the height H. Any run meshes
the hulls at its own element size and order and places them (`Sample.mesh`): breakable and
unbreakable, P1 and P2, coarse and fine assemblies start from the same packing.

A sample folder holds ``sample.json`` (this data, plus counts, seed and the resolved config)
and, written by `fdem sample`, ``sample.msh``, ``psd.png``, ``sample.png``, the packing's
``history.csv`` and ParaView fields.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fdem.errors import ConfigError
from fdem.geometry import polyhedra
from fdem.geometry.polyhedra import Hull

FORMAT = "fdem-sample-1"


@dataclass(eq=False)
class Sample:
    """hulls (body frame), rotations (N, 3, 3), translations (N, 3) [m], the container radius
    and height [m] (the height is the top platen's, measured from the bottom platen at z = 0)."""
    hulls: list
    rotations: np.ndarray
    translations: np.ndarray
    radius: float
    height: float
    seed: int = 0
    info: dict = field(default_factory=dict)  # counts, packing record, resolved config

    def __len__(self) -> int:
        return len(self.hulls)

    @property
    def placements(self) -> list:
        return list(zip(self.rotations, self.translations))

    @property
    def solid_volume(self) -> float:
        return float(sum(h.volume for h in self.hulls))

    @property
    def d_eq(self) -> np.ndarray:
        return np.array([h.d_eq for h in self.hulls])

    @property
    def d50(self) -> float:
        """Mass-median equivalent diameter [m]: where the cumulative d^3 passes half."""
        d = np.sort(self.d_eq)
        m = np.cumsum(d ** 3) / np.sum(d ** 3)
        return float(np.interp(0.5, m, d))

    @property
    def container_volume(self) -> float:
        return math.pi * self.radius ** 2 * self.height

    @property
    def void_ratio(self) -> float:
        """e = (V - V_s) / V_s, V the container's volume, V_s the particles'."""
        return void_ratio(self.container_volume, self.solid_volume)

    def placed(self, i: int):
        return self.hulls[i].placed(self.rotations[i], self.translations[i])

    def mesh(self, h: float, order: int = 1, h_relative: bool = False, msh_path=None, cap_ratio: float = 0.0, ids=None):
        """The particles meshed at element size h (absolute [m], or a fraction of each d_eq)
        and order 1 or 2, placed where the packing left them (fdem.geometry.meshing; cap_ratio >
        0 peels the thin boundary caps off, see generate_polyhedra). ids (increasing): only
        these particles (local particle k = ids[k], in mesh.particle_ids), numbered as the whole
        sample's mesh numbers them, shifted (fdem.parallel.blocks); None: all."""
        from fdem.geometry.meshing import generate_polyhedra
        from fdem.parallel.blocks import check_ids

        try:
            sel = np.arange(len(self), dtype=np.int64) if ids is None else check_ids(ids, len(self))
            if sel.size == 0:
                raise ValueError("no particles to mesh (ids is empty)")
            mesh = generate_polyhedra([self.hulls[i] for i in sel], [self.placements[i] for i in sel], h, order=order,
                                      h_relative=h_relative, msh_path=msh_path, cap_ratio=cap_ratio)
        except ValueError as e:
            raise ConfigError(f"sample mesh: {e}") from None
        mesh.particle_ids, mesh.sample_particles = sel, len(self)
        return mesh

    def largest_overlap(self, neighbours_within: float = 0.0) -> float:
        """The largest overlap depth between placed hulls, and of a hull beyond the wall or the
        platens [m] (0 if none): by the separating-axis predicate of fdem.geometry.polyhedra,
        exact for separation, a lower bound of the depth for overlapping pairs."""
        bodies = [self.placed(i) for i in range(len(self))]
        c = np.array([b.center for b in bodies])
        r = np.array([b.radius for b in bodies])
        worst = 0.0
        for i in range(len(bodies)):
            near = np.flatnonzero(np.linalg.norm(c[i + 1:] - c[i], axis=1) < r[i + 1:] + r[i] + neighbours_within) + i + 1
            for j in near:
                worst = max(worst, -polyhedra.separation(bodies[i], bodies[j]))
            v = bodies[i].vertices
            worst = max(worst, float(np.max(np.hypot(v[:, 0], v[:, 1]))) - self.radius, -float(v[:, 2].min()),
                        float(v[:, 2].max()) - self.height)
        return max(worst, 0.0)

    # --- files ---------------------------------------------------------------------------------
    def to_json(self) -> dict:
        return {"format": FORMAT, "radius_m": self.radius, "height_m": self.height, "seed": self.seed,
                "n_particles": len(self), "void_ratio": self.void_ratio, "solid_volume_m3": self.solid_volume,
                "particles": [{"d_eq_m": h.d_eq, "vertices_m": h.vertices.tolist(), "triangles": h.triangles.tolist(),
                               "rotation": R.tolist(), "translation_m": t.tolist()}
                              for h, R, t in zip(self.hulls, self.rotations, self.translations)],
                **self.info}

    def save(self, folder) -> Path:
        """Writes folder/sample.json (atomically)."""
        import os

        path = Path(folder) / "sample.json"
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        os.replace(tmp, path)
        return path


def void_ratio(container_volume: float, solid_volume: float) -> float:
    """e = (V - V_s) / V_s."""
    if not (solid_volume > 0):
        raise ConfigError(f"void ratio: the solid volume must be positive, got {solid_volume}")
    return (container_volume - solid_volume) / solid_volume


def load(folder) -> Sample:
    """The sample of a folder written by `fdem sample` (or a path to its sample.json)."""
    p = Path(folder)
    path = p / "sample.json" if p.is_dir() else p
    if not path.is_file():
        raise ConfigError(f"sample: {path} not found (make one with `fdem sample --out DIR`)")
    if p.is_dir() and not (p / "summary.json").is_file():
        raise ConfigError(f"sample: {p} is not a finished sample folder (no summary.json: the packing did not complete)")
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ConfigError(f"sample: {path} is not valid JSON ({e})") from None
    if d.get("format") != FORMAT:
        raise ConfigError(f"sample: {path} is not an fdem sample (format {d.get('format')!r}, expected {FORMAT!r})")
    try:
        hulls, R, t = [], [], []
        for q in d["particles"]:
            hulls.append(Hull(np.array(q["vertices_m"], dtype=float), np.array(q["triangles"], dtype=np.int64), float(q["d_eq_m"])))
            R.append(np.array(q["rotation"], dtype=float))
            t.append(np.array(q["translation_m"], dtype=float))
        info = {k: v for k, v in d.items() if k not in ("format", "radius_m", "height_m", "seed", "particles", "n_particles",
                                                         "void_ratio", "solid_volume_m3")}
        s = Sample(hulls, np.array(R).reshape(-1, 3, 3), np.array(t).reshape(-1, 3), float(d["radius_m"]), float(d["height_m"]),
                   int(d.get("seed", 0)), info)
    except (KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"sample: {path} is incomplete or corrupted ({type(e).__name__}: {e})") from None
    if len(s) == 0 or not (s.radius > 0 and s.height > 0):
        raise ConfigError(f"sample: {path} has no particles or no container")
    for i, Ri in enumerate(s.rotations):
        if not (abs(np.linalg.det(Ri) - 1) < 1e-9 and np.allclose(Ri @ Ri.T, np.eye(3), atol=1e-9)):
            raise ConfigError(f"sample: {path}: the placement of particle {i} is not a rotation")
    return s
