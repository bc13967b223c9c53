// fdem::solver — the highest squared frequency omega_max^2 of the assembled system, the limit
// of the explicit step (dt < 2 / omega_max): the largest eigenvalue of M^-1 K with
//   K = the bulk's tangent at x (central differences of the blocks' internal force; no
//       viscosity) + the stiffness model of every term that has one (ForceTerm::add_stiffness:
//       the CIE springs, the contact face springs, the cylinder wall), assembled, not summed,
// by Lanczos on the symmetric D K D, D = M^-1/2 (matrix-free, plain three-term recurrence:
// the largest Ritz value converges first and lost orthogonality only adds copies of it).
// Terms without a stiffness model (membrane, pressure, ...) are returned as the sum of their
// bounds (Weyl: lambda_max(A + B) <= lambda_max(A) + lambda_max(B)), for the caller to add.
// The Ritz value theta is a lower bound of lambda_max; theta + residual is returned too (an
// eigenvalue lies within the residual ||D K D y - theta y|| of theta). The caller's margin and
// cap: fdem.run.time_step (docs/performance.md, "Stable time step").
// Determinism: serial loops in index order, a fixed start vector (from each dof's number in the
// whole model) and correctly rounded dot products (core::RoundedSum), so the estimate is the
// same doubles for any thread count, and, on MPI ranks that each hold some of the particles
// (Distributed: each rank's dofs of its own nodes, the sums over the ranks exact), for any
// number of ranks (the operator is block-diagonal over the particles: bulk, CIEs, contact faces
// and wall act within one). Units: 1/s^2.
#pragma once

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "fdem/bulk/elements.hpp"
#include "fdem/core/rounded_sum.hpp"
#include "fdem/core/term.hpp"
#include "fdem/parallel/communicator.hpp"

namespace fdem::solver {

struct FrequencyEstimate {
  double ritz = 0.0;        ///< largest Ritz value theta of the assembled operator [1/s^2]
  double residual = 0.0;    ///< ||D K D y - theta y|| of its Ritz vector y [1/s^2]
  double weyl = 0.0;        ///< sum of the bounds of the terms without a stiffness model [1/s^2]
  std::vector<double> weyl_terms;  ///< [term] its bound if it has no stiffness model, else 0 [1/s^2]
  int iterations = 0;       ///< Lanczos steps taken
  bool converged = false;   ///< residual <= rel_tol * theta within max_iterations
};

namespace detail {
// A start vector in [-1, 1) from the index alone (splitmix64): the same on every machine.
inline double start_component(std::uint64_t i) {
  std::uint64_t z = (i + 1) * 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * 0x1.0p-52 - 1.0;
}
}  // namespace detail

/// The estimate on MPI ranks that each hold some of the particles: the rank's own dofs (books[node]
/// = 1: its own nodes, and on one rank the nodes of no cell), each node's number in the whole
/// model, and the whole model's extent (the finite-difference step is relative to it).
struct Distributed {
  const parallel::Communicator* comm = nullptr;
  const std::uint8_t* books = nullptr;       // [node]
  const std::int32_t* node_global = nullptr;  // [node]
  double extent = 0.0;                        // [m]
};

/// omega_max^2 of M^-1 K at positions x [n*3] for nodal masses mass [n] (see the header).
inline FrequencyEstimate highest_frequency(std::vector<bulk::Elements>& blocks,
                                           const std::vector<std::shared_ptr<core::ForceTerm>>& terms,
                                           const std::vector<double>& mass, const std::vector<double>& x,
                                           int max_iterations = 300, double rel_tol = 1e-3, const Distributed* dist = nullptr) {
  const std::size_t ndof = x.size();
  FrequencyEstimate out;
  const bool ranks = dist && dist->comm && !dist->comm->serial();
  auto mine = [&](std::size_t i) { return !dist || !dist->books || dist->books[i / 3]; };
  auto dot = [&](const std::vector<double>& a, const std::vector<double>& b) {  // correctly rounded: any split gives the same bits
    core::RoundedSum s;
    for (std::size_t i = 0; i < a.size(); ++i)
      if (mine(i)) s.add(a[i] * b[i]);
    if (!ranks) return s.value();
    core::RoundedSum all;
    for (double p : dist->comm->allgatherv(s.partials())) all.add(p);
    return all.value();
  };
  std::vector<const core::ForceTerm*> with_model;
  std::vector<double> probe(ndof, 0.0), kv(ndof, 0.0);
  for (const auto& t : terms) {  // which terms have an operator (a call on zeros tells)
    if (t->add_stiffness(probe.data(), kv.data())) {
      with_model.push_back(t.get());
      out.weyl_terms.push_back(0.0);
    } else {
      out.weyl_terms.push_back(t->omega2_bound(mass.data()));
      out.weyl += out.weyl_terms.back();
    }
  }
  std::vector<double> dinv(ndof);  // D = M^-1/2 per dof
  for (std::size_t i = 0; i < ndof; ++i) dinv[i] = 1.0 / std::sqrt(mass[i / 3]);
  double extent = 0.0;  // the finite-difference step is relative to the size of the system
  for (int d = 0; d < 3; ++d) {
    double lo = INFINITY, hi = -INFINITY;
    for (std::size_t i = static_cast<std::size_t>(d); i < ndof; i += 3) lo = std::min(lo, x[i]), hi = std::max(hi, x[i]);
    if (ndof) extent = std::max(extent, hi - lo);
  }
  if (dist) extent = dist->extent;  // the whole model's
  std::vector<double> xp(ndof), xm(ndof), fp(ndof), fm(ndof);
  auto apply = [&](const std::vector<double>& q, std::vector<double>& w) {  // w = D K D q
    std::vector<double> u(ndof);
    double umax = 0.0;
    for (std::size_t i = 0; i < ndof; ++i) u[i] = dinv[i] * q[i], umax = std::max(umax, std::abs(u[i]));
    if (ranks) dist->comm->max(&umax, 1);
    std::fill(w.begin(), w.end(), 0.0);
    if (!blocks.empty() && umax > 0.0 && extent > 0.0) {
      const double h = 1e-7 * extent / umax;  // central difference: O(h^2) and roundoff ~1e-16/1e-7
      for (std::size_t i = 0; i < ndof; ++i) xp[i] = x[i] + h * u[i], xm[i] = x[i] - h * u[i];
      std::fill(fp.begin(), fp.end(), 0.0);
      std::fill(fm.begin(), fm.end(), 0.0);
      for (auto& b : blocks) {
        b.add_internal_force(xp.data(), nullptr, fp.data());
        b.add_internal_force(xm.data(), nullptr, fm.data());
      }
      for (std::size_t i = 0; i < ndof; ++i) w[i] = (fp[i] - fm[i]) / (2.0 * h);
    }
    for (const core::ForceTerm* t : with_model) t->add_stiffness(u.data(), w.data());
    for (std::size_t i = 0; i < ndof; ++i) w[i] = mine(i) ? w[i] * dinv[i] : 0.0;  // another rank's dofs are its own
  };
  if (!ranks && ndof == 0) return out;

  std::vector<double> q(ndof), q_prev(ndof, 0.0), w(ndof);
  for (std::size_t i = 0; i < ndof; ++i) {
    const std::uint64_t g = dist && dist->node_global ? 3 * static_cast<std::uint64_t>(dist->node_global[i / 3]) + i % 3 : i;
    q[i] = mine(i) ? detail::start_component(g) : 0.0;
  }
  const double n0 = std::sqrt(dot(q, q));
  for (double& e : q) e /= n0;
  std::vector<double> alpha, beta;  // T_k: diagonal alpha, off-diagonal beta
  double beta_prev = 0.0;
  for (int k = 0; k < max_iterations; ++k) {
    apply(q, w);
    for (std::size_t i = 0; i < ndof; ++i) w[i] -= beta_prev * q_prev[i];
    const double a = dot(q, w);
    for (std::size_t i = 0; i < ndof; ++i) w[i] -= a * q[i];
    const double b = std::sqrt(dot(w, w));
    alpha.push_back(a);
    out.iterations = k + 1;
    // Ritz pair of T_k: theta and the last component s of its eigenvector; residual = b |s|.
    const Eigen::Index m = static_cast<Eigen::Index>(alpha.size());
    Eigen::VectorXd diag = Eigen::Map<Eigen::VectorXd>(alpha.data(), m);
    Eigen::VectorXd sub = m > 1 ? Eigen::VectorXd(Eigen::Map<Eigen::VectorXd>(beta.data(), m - 1)) : Eigen::VectorXd();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es;
    es.computeFromTridiagonal(diag, sub, Eigen::ComputeEigenvectors);
    out.ritz = es.eigenvalues()(m - 1);
    out.residual = b * std::abs(es.eigenvectors()(m - 1, m - 1));
    if (out.residual <= rel_tol * out.ritz || !(b > 1e-14 * std::abs(out.ritz))) {  // converged, or an invariant subspace
      out.converged = true;
      break;
    }
    beta.push_back(b);
    beta_prev = b;
    q_prev.swap(q);
    for (std::size_t i = 0; i < ndof; ++i) q[i] = w[i] / b;
  }
  return out;
}

}  // namespace fdem::solver
