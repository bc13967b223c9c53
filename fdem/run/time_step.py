"""The stable time step of a run: central differences are stable below 2/omega_max, omega_max^2
the largest eigenvalue of M^-1 K. Two estimates of omega_max^2:

- "bounds": the bulk's element bound (Irons) plus every term's bound (Weyl's inequality for a sum
  of stiffnesses): safe, and conservative where the largest terms peak at different nodes;
- "assembled" (default): Lanczos on the assembled operator, the bulk's tangent plus the stiffness
  models of the CIEs, the contact faces and the cylinder wall (C++ solver/stable_step.hpp), with
  a margin, plus the bounds of the terms that have no operator (membrane, pressure), and never
  above "bounds".

docs/performance.md ("Stable time step") has the measured gains and the test against dense
eigen-solves.
"""

from __future__ import annotations

from dataclasses import dataclass

# Lanczos gives theta <= lambda_max; an eigenvalue lies within the residual r of theta, and the
# run stops at r <= 1e-3 theta. The margin covers a top eigenvalue that the start vector barely
# sees (the test finds theta + r within 1e-3 of the dense solve's largest eigenvalue).
LANCZOS_MARGIN = 0.02
LANCZOS_TOL = 1e-3
LANCZOS_MAX_ITERATIONS = 300


@dataclass(frozen=True)
class StepEstimate:
    omega2: float         # the estimate the step comes from [1/s^2]
    omega2_bounds: float  # the sum of the bounds (an upper bound) [1/s^2]
    method: str           # "assembled" or "bounds"
    iterations: int = 0   # Lanczos steps (assembled)
    converged: bool = True

    def summary(self) -> dict:
        return {"step_estimate": self.method, "omega2_max_per_s2": self.omega2, "omega2_bounds_per_s2": self.omega2_bounds,
                "lanczos_iterations": self.iterations, "lanczos_converged": self.converged}


def estimate(model, terms, solver, method: str) -> StepEstimate:
    """omega_max^2 of a run: model the BulkModel, terms its other terms (fdem Terms), solver the
    ExplicitSolver built on them (at its current positions)."""
    bounds = model.omega2() + sum(t.omega2(model.mass) for t in terms)
    if method == "bounds":
        return StepEstimate(bounds, bounds, method)
    r = solver.highest_frequency(LANCZOS_MAX_ITERATIONS, LANCZOS_TOL)
    assembled = (1.0 + LANCZOS_MARGIN) * (r["ritz"] + r["residual"]) + r["weyl"]
    return StepEstimate(min(assembled, bounds), bounds, method, int(r["iterations"]), bool(r["converged"]))
