"""Rigid platens (paper Sect. 3: the grain between two rigid platens, bottom fixed, top moving;
friction 0.1): planes with penalty contact and Coulomb friction that translate along a
prescribed displacement history. The C++ side lives in the contact driver
(contact/platens.hpp, contact/driver.hpp); this term declares the config table ``platens``,
builds them, and reports their forces and displacements. Doc: docs/contact.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fdem.config.params import NamedTable, Param, Section, finite, nonnegative, one_of
from fdem.errors import ConfigError
from fdem.physics.term import Term

AXES = "xyz"
FACES = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max", "point")


def _nonzero_normal(v) -> str | None:
    return None if math.sqrt(sum(x * x for x in v)) > 0 else "must not be zero"


_nonzero_normal.text = 'non-zero'


def _positive_time(v) -> str | None:
    return None if v > 0 else "must be > 0"


_positive_time.text = '> 0'


PLATEN = Section({
    "at": Param("z_min", doc='the plane of that face of the mesh\'s bounding box, normal into the mesh; "point": use point and normal',
                check=one_of(*FACES)),
    "gap": Param(0.0, "m", "distance of the plane from that face, away from the mesh", finite),
    "point": Param([0.0, 0.0, 0.0], "m", 'a point of the plane (at = "point")'),
    "normal": Param([0.0, 0.0, 1.0], "-", 'its normal into the allowed side (at = "point"; normalised)', _nonzero_normal),
    "velocity": Param([0.0, 0.0, 0.0], "m/s", "prescribed velocity"),
    "until": Param(math.inf, "s", "the platen stops (is held) from this time on", _positive_time),
    "ramp": Param(0.0, "s", "the velocity rises smoothly from 0 over this time, v (1 - cos(pi t/ramp))/2; 0 = at once",
                  nonnegative),
    "penalty": Param(0.0, "Pa/m", "k of U = k int d dV; 0 = 8 eps_p / mean height of the contact faces (a mirrored element)",
                     nonnegative, "docs/contact.md"),
}, doc="One rigid platen: a plane with the unit normal into the allowed side, translated along a prescribed velocity.")

PLATENS = NamedTable(PLATEN, doc="User-named rigid platens (fdem.physics.platens), each a table with the keys of PLATEN; "
                     "they need contact.enabled.")


@dataclass
class Platen:
    name: str
    index: int
    point: np.ndarray
    normal: np.ndarray
    velocity: np.ndarray
    until: float
    penalty: float


def _platen_plane(spec: dict, X: np.ndarray, name: str, extent=None) -> tuple[np.ndarray, np.ndarray]:
    at = spec["at"]
    if at == "point":
        n = np.asarray(spec["normal"], dtype=float)
        return np.asarray(spec["point"], dtype=float), n / np.linalg.norm(n)
    axis = AXES.index(at[0])
    lo, hi = (X.min(axis=0), X.max(axis=0)) if extent is None else extent
    n = np.zeros(3)
    p = 0.5 * (lo + hi)
    if at.endswith("min"):
        n[axis] = 1.0
        p[axis] = lo[axis] - spec["gap"]
    else:
        n[axis] = -1.0
        p[axis] = hi[axis] + spec["gap"]
    return p, n


def platen_path(velocity: np.ndarray, ramp: float, until: float, segments: int = 32):
    """Displacement table (t, u, v_after) of a platen: the velocity rises smoothly from 0 to
    `velocity` over `ramp` seconds, v(t) = v (1 - cos(pi t / ramp)) / 2, so that the loading
    starts without an impact (quasi-static start), stays constant, and stops at `until` (held).
    The table is piecewise linear in u with `segments` pieces over the ramp (the exact u at the
    nodes: u = v (t - ramp/pi sin(pi t/ramp)) / 2)."""
    v = np.asarray(velocity, dtype=float)

    def u(t):
        t = np.asarray(t, dtype=float)
        if ramp <= 0:
            return t[:, None] * v[None, :]
        inside = 0.5 * (t - ramp / math.pi * np.sin(math.pi * np.minimum(t, ramp) / ramp))
        after = t - 0.5 * ramp
        return np.where(t < ramp, inside, after)[:, None] * v[None, :]

    t_end = min(ramp, until)
    ts = list(np.linspace(0.0, t_end, segments + 1)) if ramp > 0 else [0.0]
    if until > ts[-1] and math.isfinite(until):
        ts.append(until)
    t = np.array(ts)
    return t, u(t), (np.zeros(3) if math.isfinite(until) else v.copy())




def phased_path(direction, phases: list[tuple[float, float, float]], segments: int = 32):
    """Displacement table (t, u, v_after) of a platen whose speed changes smoothly in phases
    [(ramp, speed, hold), ...]: in each the speed goes from the previous phase's (0 before the
    first) to `speed` [m/s] over `ramp` s as a + (b - a) (1 - cos(pi tau / ramp)) / 2, then stays
    for `hold` s; the last phase's hold is infinite (the platen keeps moving along the unit vector
    `direction`). Piecewise linear in u with `segments` pieces per ramp, exact at the nodes."""
    d = np.asarray(direction, dtype=float)
    ts, us = [0.0], [0.0]
    a = 0.0
    for k, (ramp, b, hold) in enumerate(phases):
        t0, u0 = ts[-1], us[-1]
        if ramp > 0:
            for tau in np.linspace(0.0, ramp, segments + 1)[1:]:
                ts.append(t0 + tau)
                us.append(u0 + a * tau + 0.5 * (b - a) * (tau - ramp / math.pi * math.sin(math.pi * tau / ramp)))
        if k < len(phases) - 1 and hold > 0:
            ts.append(ts[-1] + hold)
            us.append(us[-1] + b * hold)
        a = b
    return np.array(ts), np.array(us)[:, None] * d[None, :], a * d


def phased_speed(phases: list[tuple[float, float, float]], tau: float) -> float:
    """The speed [m/s] of phased_path(phases) at time tau from its start."""
    a, t0 = 0.0, 0.0
    for k, (ramp, b, hold) in enumerate(phases):
        if tau < t0 + ramp:
            return a + 0.5 * (b - a) * (1.0 - math.cos(math.pi * (tau - t0) / ramp))
        if k == len(phases) - 1 or tau < t0 + ramp + hold:
            return b
        a, t0 = b, t0 + ramp + hold
    return a


@dataclass(eq=False)
class Platens(Term):
    """The platens of a run (their C++ state is in the contact driver), as a term: history
    columns (force of the particles ON each platen, i.e. the reaction that holds it, positive
    along +axis; its normal force; its displacement) and the largest normal force."""
    driver: object
    items: list = field(default_factory=list)

    name = "platens"

    def distribute(self, partition) -> "Platens":
        """The platens live in the contact driver, which sums their forces over the ranks."""
        return self

    def columns(self, run, e: dict) -> dict:
        row = {}
        for p in self.items:
            s = self.driver.platen(p.index)
            for i, a in enumerate(AXES):
                row[f"platen_{p.name}_force_{a}_N"] = -float(s["force"][i])
            row[f"platen_{p.name}_normal_force_N"] = float(s["normal_force"])
            for i, a in enumerate(AXES):
                row[f"platen_{p.name}_disp_{a}_m"] = float(s["displacement"][i])
        return row

    def get(self, name: str) -> Platen:
        return next(p for p in self.items if p.name == name)

    def state(self, name: str) -> dict:
        """Point, normal, displacement, force on the particles, normal force, work of a platen."""
        return self.driver.platen(self.get(name).index)

    def hold(self, name: str, t: float, at=None) -> None:
        """The platen stays where it is (or at displacement `at`) from time t on (ends a motion
        or stress control)."""
        u = np.asarray(self.state(name)["displacement"] if at is None else at, dtype=float)
        self.driver.set_platen_path(self.get(name).index, np.array([t]), u[None, :], np.zeros(3))

    def move_phased(self, name: str, t: float, direction, phases: list[tuple[float, float, float]]) -> None:
        """From time t on, the platen moves along `direction` with the speeds of `phases`
        (phased_path), from its displacement at the last update."""
        u0 = np.asarray(self.state(name)["displacement"], dtype=float)
        ts, us, v_after = phased_path(direction, phases)
        self.driver.set_platen_path(self.get(name).index, t + ts, u0[None, :] + us, v_after)

    def move_to(self, name: str, t: float, target, speed: float, start=None) -> float:
        """From time t on, the platen moves at constant `speed` [m/s] in a straight line from its
        displacement at the last update (or `start`) to the displacement `target` [m] and stops
        there exactly; returns the time of arrival."""
        u0 = np.asarray(self.state(name)["displacement"] if start is None else start, dtype=float)
        u1 = np.asarray(target, dtype=float)
        if not speed > 0:
            raise ConfigError(f"platen {name}: the speed must be positive, got {speed}")
        t1 = t + float(np.linalg.norm(u1 - u0)) / speed
        if not t1 > t:  # already there
            self.hold(name, t, at=u1)
            return t
        self.driver.set_platen_path(self.get(name).index, np.array([t, t1]), np.vstack([u0, u1]), np.zeros(3))
        return t1

    def servo(self, name: str, target_force: float, gain: float, vmax: float, stop: float = math.inf) -> None:
        """Stress control: the platen moves along its normal at gain (target - N), at most vmax,
        and advances no further than a displacement `stop` [m] along its normal."""
        self.driver.set_platen_servo(self.get(name).index, target_force, gain, vmax, stop)

    def summary(self, run, rows: list[dict]) -> dict:
        return {f"platen_{p.name}_max_normal_force_N": max(r[f"platen_{p.name}_normal_force_N"] for r in rows)
                for p in self.items}


def build_platens(driver, X: np.ndarray, eps_p: float, platens_cfg: dict, extent=None, h_mean=None) -> Platens:
    """Adds the platens of the config table ``platens`` to a contact driver. extent = (lo, hi)
    and h_mean: the whole model's box and mean face height, when the driver's model holds some
    of the particles (default: its own)."""
    out = Platens(driver=driver)
    h_mean = driver.mean_face_height if h_mean is None else h_mean
    for name, spec in platens_cfg.items():
        point, normal = _platen_plane(spec, X, name, extent)
        penalty = spec["penalty"] if spec["penalty"] > 0 else 8.0 * eps_p / h_mean
        try:
            k = driver.add_platen(point, normal, penalty)
        except ValueError as e:
            raise ConfigError(f"platens.{name}: {e}") from None
        v = np.asarray(spec["velocity"], dtype=float)
        until = spec["until"]
        driver.set_platen_path(k, *platen_path(v, spec["ramp"], until))
        out.items.append(Platen(name, k, point, normal, v, until, penalty))
    return out
