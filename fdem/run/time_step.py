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

import numpy as np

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


def estimate(model, terms, solver, method: str, partition=None) -> StepEstimate:
    """omega_max^2 of a run: model the BulkModel, terms its other terms (fdem Terms), solver the
    ExplicitSolver built on them (at its current positions). partition: MPI ranks whose models
    each hold some of the particles (fdem.parallel.partition.Partition with a numbering; the
    solver and terms distributed): the whole model's estimate, the same bits as one process
    (every bound is a max over elements or nodes: the max over the ranks; the Lanczos dot
    products are correctly rounded over the ranks)."""
    split = partition is not None and partition.numbering is not None
    own = [model.omega2()] + [t.omega2(model.mass) for t in terms]
    if split:  # each bound's max over the ranks (one exchange: the ranks' term lists are alike)
        own = list(np.max(np.array(partition.comm.allgather(own), dtype=float), axis=0))
    bounds = own[0] + sum(own[1:])
    if method == "bounds":
        return StepEstimate(bounds, bounds, method)
    if split:
        flags = partition.node_flags()
        books = ((flags == 1) | ((flags == 2) & (partition.rank == 0))).astype(np.uint8)
        nodes, _ = partition.node_numbers(len(flags))
        r = solver.highest_frequency(LANCZOS_MAX_ITERATIONS, LANCZOS_TOL, comm=partition.kernel, books=books,
                                     node_global=nodes.astype(np.int32), extent=whole_extent(model))
        # the terms without a stiffness model: each its bound's max over the ranks
        weyl = float(np.sum(np.max(np.array(partition.comm.allgather(list(r["weyl_terms"])), dtype=float), axis=0)))
    else:
        r = solver.highest_frequency(LANCZOS_MAX_ITERATIONS, LANCZOS_TOL)
        weyl = r["weyl"]
    assembled = (1.0 + LANCZOS_MARGIN) * (r["ritz"] + r["residual"]) + weyl
    return StepEstimate(min(assembled, bounds), bounds, method, int(r["iterations"]), bool(r["converged"]))


def whole_extent(model) -> float:
    """The largest side of the whole model's box [m] (its particles' nodes from the numbering's
    blocks, and the nodes of no cell that every rank holds), as the Lanczos estimate takes it."""
    lo, hi = model.numbering.extent(model.layout.X)
    return float((hi - lo).max())
