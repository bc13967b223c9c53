// fdem::membrane::Elements — 3-node membrane triangles (in-plane forces only, no bending) with
// the incompressible plane-stress laws of fdem/membrane/law.hpp: the membrane around the
// triaxial sample (paper Sect. 4.2). Formulas, tension-field law, verification: docs/membrane.md.
//
// Contract
//   Units: SI (m, N, Pa, J, kg, s).
//   Geometry: triangles [n_tri][3] of node ids into a global numbering of n_nodes nodes (the
//     membrane may use a subset), reference positions X [n_nodes][3]. Total Lagrangian: each
//     triangle keeps a local orthonormal frame of its reference plane (e1 along X1 - X0) and the
//     inverse of its reference edge matrix; F = [x1 - x0, x2 - x0] Dm^-1 is the 3x2 surface
//     gradient, C = F^T F, U = t0 A0 W(C) per triangle.
//   Forces: update(x) stores f = -dU/dx, the force the membrane exerts on the nodes (the sign of
//     contact::Driver's slots: an explicit solver whose f_int is +dU/dx adds them with scale -1).
//     Each triangle writes its own slots [tri][3 nodes][3]; node_force()/add_forces() sum them
//     per node through a core::SlotGather in a fixed order, so forces and energies are bitwise
//     the same for any number of OpenMP threads.
//   Calling rule: update(x) at the positions of the step, then node_force / add_forces /
//     stored_energy / stretch / stress / resultant_force read that update (on MPI ranks:
//     compute(), then share_output() for the per-triangle output; the update binding refuses). The law has no
//     history: update() may be called any number of times (finite differences, line searches).
//   Threads: update() is an OpenMP loop over triangles without allocation; the readers are const.
//   Errors: setup() throws std::invalid_argument (bad parameters, node ids, degenerate reference
//     triangles); update() returns -1 or the lowest triangle whose stress cannot be evaluated
//     (non-finite positions; plain law: zero current area), whose forces and energy are set to 0.
//   Force term (core/term.hpp): name "membrane"; compute() is update(x_n) and throws
//     std::runtime_error naming the triangle that could not be evaluated; forces() are the slots
//     with scale +1 (they act on the nodes); energy().stored = stored_energy(); on_bulk_nodes()
//     is false (the membrane nodes belong to no bulk cell: the solver updates them after its
//     fused sweep); omega2_bound(mass) is the element bound with the solver's masses.
//   MPI ranks (set_partition): each rank computes the triangles at the membrane nodes it owns,
//     sums its own nodes' forces as one process does (from zero, in slot order), and compute()
//     trades them and the triangles' energies with the other ranks (one allgather): every rank
//     then reads the node forces and the stored energy of one process, bit for bit. compute()
//     is collective from then on, and so is share_output(), which completes the per-triangle
//     output (stretch, stress, direction, state) before it is read. Doc: docs/parallel.md.
#pragma once
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "fdem/core/deterministic_sum.hpp"
#include "fdem/core/slot_gather.hpp"
#include "fdem/core/term.hpp"
#include "fdem/membrane/law.hpp"
#include "fdem/parallel/communicator.hpp"

namespace fdem::membrane {

class Elements : public core::ForceTerm {
 public:
  static constexpr std::ptrdiff_t kParallelMin = 512;  ///< fewer triangles: serial loops

  /// tri [n_tri][3] node ids, X [n_nodes][3] reference positions; p is validated here.
  void setup(const std::int32_t* tri, std::ptrdiff_t n_tri, const double* X, std::ptrdiff_t n_nodes, const Params& p) {
    if (n_tri < 0 || n_nodes < 0) throw std::invalid_argument("membrane: negative triangle or node count");
    terms_ = terms(p);  // validates
    params_ = p;
    n_tri_ = n_tri;
    n_nodes_ = n_nodes;
    tri_.assign(tri, tri + 3 * n_tri);
    for (std::ptrdiff_t t = 0; t < n_tri; ++t) {
      const std::int32_t* v = &tri_[static_cast<std::size_t>(3 * t)];
      for (int k = 0; k < 3; ++k)
        if (v[k] < 0 || v[k] >= n_nodes)
          throw std::invalid_argument("membrane: triangle " + std::to_string(t) + " refers to node " + std::to_string(v[k]) + " outside [0, " + std::to_string(n_nodes) + ")");
      if (v[0] == v[1] || v[1] == v[2] || v[0] == v[2])
        throw std::invalid_argument("membrane: triangle " + std::to_string(t) + " repeats a node");
    }
    minv_.assign(static_cast<std::size_t>(3 * n_tri), 0.0);
    area0_.assign(static_cast<std::size_t>(n_tri), 0.0);
    for (std::ptrdiff_t t = 0; t < n_tri; ++t) {
      const std::int32_t* v = &tri_[static_cast<std::size_t>(3 * t)];
      const Eigen::Map<const Eigen::Vector3d> X0(X + 3 * v[0]), X1(X + 3 * v[1]), X2(X + 3 * v[2]);
      const Eigen::Vector3d G1 = X1 - X0, G2 = X2 - X0;
      // Local frame e1 = G1/|G1|, e2 in the plane: P1 = (L1, 0), P2 = (G2.e1, |G1 x G2|/L1), so
      // Dm = [[L1, p], [0, q]] is upper triangular and so is Dm^-1 = [[1/L1, -p/(L1 q)], [0, 1/q]].
      const double L1 = G1.norm(), cross = G1.cross(G2).norm();
      if (!(cross > 1e-10 * L1 * G2.norm()) || !std::isfinite(cross))
        throw std::invalid_argument("membrane: reference triangle " + std::to_string(t) + " is degenerate (area " + detail::num(0.5 * cross) + " m^2)");
      const double p0 = G2.dot(G1) / L1, q = cross / L1;
      minv_[3 * t] = 1.0 / L1;
      minv_[3 * t + 1] = -p0 / (L1 * q);
      minv_[3 * t + 2] = 1.0 / q;
      area0_[t] = 0.5 * cross;
    }
    gather_.build(n_nodes, tri_.size(), [&](std::size_t s) { return static_cast<std::int64_t>(tri_[s]); },
                  [](std::size_t s) { return 3 * s; }, [](std::size_t) { return true; });
    slot_.assign(static_cast<std::size_t>(9 * n_tri), 0.0);
    energy_.assign(static_cast<std::size_t>(n_tri), 0.0);
    stretch_.assign(static_cast<std::size_t>(3 * n_tri), 1.0);
    stress_.assign(static_cast<std::size_t>(2 * n_tri), 0.0);
    dir_.assign(static_cast<std::size_t>(3 * n_tri), 0.0);
    state_.assign(static_cast<std::size_t>(n_tri), static_cast<std::uint8_t>(State::Slack));
  }

  /// Forces -dU/dx into the slots, energies and per-triangle output at positions x [n_nodes][3].
  /// Returns -1 or the lowest triangle that could not be evaluated (its forces are zero).
  std::ptrdiff_t update(const double* x) {
    const double t0 = params_.thickness;
    const Compression mode = params_.compression;
    std::ptrdiff_t bad = std::numeric_limits<std::ptrdiff_t>::max();
    // On MPI ranks only the triangles at this rank's nodes (set_partition).
    const std::ptrdiff_t n_run = distributed_ ? static_cast<std::ptrdiff_t>(active_.size()) : n_tri_;
    // Small membranes run serially: starting threads costs more than the loop.
#pragma omp parallel for schedule(static) reduction(min : bad) if (n_run > kParallelMin)
    for (std::ptrdiff_t j = 0; j < n_run; ++j) {
      const std::ptrdiff_t t = distributed_ ? active_[static_cast<std::size_t>(j)] : j;
      const std::int32_t* v = &tri_[static_cast<std::size_t>(3 * t)];
      const double *x0 = x + 3 * v[0], *x1 = x + 3 * v[1], *x2 = x + 3 * v[2];
      const double a = minv_[3 * t], b = minv_[3 * t + 1], d = minv_[3 * t + 2];
      double F0[3], F1[3];  // columns of F = [g1, g2] Dm^-1: F0 = a g1, F1 = b g1 + d g2
      for (int i = 0; i < 3; ++i) {
        const double g1 = x1[i] - x0[i], g2 = x2[i] - x0[i];
        F0[i] = a * g1;
        F1[i] = b * g1 + d * g2;
      }
      const double C[3] = {F0[0] * F0[0] + F0[1] * F0[1] + F0[2] * F0[2], F1[0] * F1[0] + F1[1] * F1[1] + F1[2] * F1[2],
                           F0[0] * F1[0] + F0[1] * F1[1] + F0[2] * F1[2]};
      Point pt;
      double* fs = &slot_[static_cast<std::size_t>(9 * t)];
      if (!evaluate(terms_, mode, C, pt)) {
        bad = std::min(bad, t);
        for (int k = 0; k < 9; ++k) fs[k] = 0.0;
        energy_[t] = 0.0;
        for (int k = 0; k < 3; ++k) stretch_[3 * t + k] = std::numeric_limits<double>::quiet_NaN();
        stress_[2 * t] = stress_[2 * t + 1] = std::numeric_limits<double>::quiet_NaN();
        continue;
      }
      const double w = t0 * area0_[t];
      // dU/dx_1 = w (a P0 + b P1), dU/dx_2 = w d P1, dU/dx_0 = -(both), with P = F S the first
      // Piola-Kirchhoff stress (3x2): dU = w S : F^T dF = w (F S Dm^-T) : [dx1 - dx0, dx2 - dx0].
      for (int i = 0; i < 3; ++i) {
        const double P0 = F0[i] * pt.S[0] + F1[i] * pt.S[2], P1 = F0[i] * pt.S[2] + F1[i] * pt.S[1];
        const double h1 = w * (a * P0 + b * P1), h2 = w * d * P1;
        fs[i] = h1 + h2;
        fs[3 + i] = -h1;
        fs[6 + i] = -h2;
      }
      energy_[t] = w * pt.W;
      for (int k = 0; k < 3; ++k) stretch_[3 * t + k] = pt.stretch[k];
      stress_[2 * t] = pt.sigma[0];
      stress_[2 * t + 1] = pt.sigma[1];
      // Current direction of lambda1: F dir / |F dir| (|F dir| = lambda1).
      double e[3], n2 = 0.0;
      for (int i = 0; i < 3; ++i) {
        e[i] = F0[i] * pt.dir[0] + F1[i] * pt.dir[1];
        n2 += e[i] * e[i];
      }
      const double inv = n2 > 0.0 ? 1.0 / std::sqrt(n2) : 0.0;
      for (int i = 0; i < 3; ++i) dir_[3 * t + i] = e[i] * inv;
      state_[t] = static_cast<std::uint8_t>(pt.state);
    }
    return bad == std::numeric_limits<std::ptrdiff_t>::max() ? -1 : bad;
  }

  /// out[0..2] += the membrane force on node n (zero for nodes without triangles): the node's
  /// sum of its slots from zero, then added (the same double on any number of ranks).
  void node_force(std::ptrdiff_t n, double* out) const {
    double s[3] = {0.0, 0.0, 0.0};
    if (distributed_) {
      for (int i = 0; i < 3; ++i) s[i] = node_force_[3 * static_cast<std::size_t>(n) + i];
    } else {
      gather_.add_node_force(n, slot_.data(), s);
    }
    for (int i = 0; i < 3; ++i) out[i] += s[i];
  }

  /// f[3n + i] += scale * (membrane force on node n), every node.
  void add_forces(double* f, double scale = 1.0) const {
    if (distributed_)
      node_table_.add_forces(node_force_.data(), f, scale);
    else
      gather_.add_forces(slot_.data(), f, scale);
  }

  /// MPI ranks: owner[n] (n = 0..n_nodes) is the rank that owns node n (read at the nodes of
  /// triangles only). This rank computes the triangles with a vertex it owns; each triangle's
  /// energy and output are reported by the owner of its first vertex. Every rank must pass the
  /// same owners. One rank: nothing changes.
  void set_partition(const parallel::Communicator& c, const std::int32_t* owner, std::ptrdiff_t n) {
    if (n != n_nodes_) throw std::invalid_argument("membrane: set_partition needs one owner per node (" + std::to_string(n_nodes_) + "), got " + std::to_string(n));
    if (c.serial()) return;
    const int me = c.rank();
    // The ranks name a membrane node by its place among the membrane's nodes (the j-th node with
    // triangles): models of some particles put the membrane after their own nodes, at different ids.
    std::vector<std::int32_t> mnodes, own_nodes, own_places;
    std::string error;
    for (std::ptrdiff_t v = 0; v < n_nodes_; ++v) {
      if (!gather_.has_slots(v)) continue;
      if ((owner[v] < 0 || owner[v] >= c.size()) && error.empty())
        error = "membrane: node " + std::to_string(v) + " has owner " + std::to_string(owner[v]) + ", not a rank of " + std::to_string(c.size());
      if (owner[v] == me) {
        own_nodes.push_back(static_cast<std::int32_t>(v));
        own_places.push_back(static_cast<std::int32_t>(mnodes.size()));
      }
      mnodes.push_back(static_cast<std::int32_t>(v));
    }
    double failed = error.empty() ? 0.0 : 1.0;  // every rank fails alike, before any collective of the split
    c.max(&failed, 1);
    if (failed > 0.0) throw std::invalid_argument(error.empty() ? "membrane: another rank was given a bad node owner" : error);
    const std::ptrdiff_t n_membrane = static_cast<std::ptrdiff_t>(mnodes.size());
    std::vector<std::int32_t> active, own_tri;
    for (std::ptrdiff_t t = 0; t < n_tri_; ++t) {
      const std::int32_t* v = &tri_[static_cast<std::size_t>(3 * t)];
      if (owner[v[0]] == me || owner[v[1]] == me || owner[v[2]] == me) active.push_back(static_cast<std::int32_t>(t));
      if (owner[v[0]] == me) own_tri.push_back(static_cast<std::int32_t>(t));
    }
    std::vector<int> node_count, tri_count;
    std::vector<std::int32_t> all_nodes = c.allgatherv(own_places, &node_count);
    std::vector<std::int32_t> all_tri = c.allgatherv(own_tri, &tri_count);
    // the same on every rank (gathered): all ranks throw alike
    if (static_cast<std::ptrdiff_t>(all_nodes.size()) != n_membrane || static_cast<std::ptrdiff_t>(all_tri.size()) != n_tri_)
      throw std::invalid_argument("membrane: the ranks were given different node owners");
    for (std::int32_t& j : all_nodes) {
      if (j < 0 || j >= n_membrane) throw std::invalid_argument("membrane: the ranks hold different membranes");
      j = mnodes[static_cast<std::size_t>(j)];  // this model's id
    }
    // committed only now: a failed split leaves the term as it was
    active_ = std::move(active);
    own_nodes_ = std::move(own_nodes);
    own_tri_ = std::move(own_tri);
    all_nodes_ = std::move(all_nodes);
    all_tri_ = std::move(all_tri);
    node_count_ = std::move(node_count);
    tri_count_ = std::move(tri_count);
    if (node_force_.size() != 3 * static_cast<std::size_t>(n_nodes_)) node_force_.assign(3 * static_cast<std::size_t>(n_nodes_), 0.0);  // kept at a new split: every rank's are the whole membrane's
    node_table_.build(n_nodes_, all_nodes_.size(), [&](std::size_t k) { return static_cast<std::int64_t>(all_nodes_[k]); },
                      [&](std::size_t k) { return 3 * static_cast<std::size_t>(all_nodes_[k]); }, [](std::size_t) { return true; });
    comm_ = c;
    distributed_ = true;
  }

  /// MPI ranks: every rank's per-triangle output (stretch, stress, direction, state) of the last
  /// update, gathered (collective). One rank: nothing to do.
  void share_output() {
    if (!distributed_) return;
    std::vector<double> mine;
    mine.reserve(9 * own_tri_.size());
    for (const std::int32_t t : own_tri_) {
      for (int k = 0; k < 3; ++k) mine.push_back(stretch_[3 * static_cast<std::size_t>(t) + k]);
      for (int k = 0; k < 2; ++k) mine.push_back(stress_[2 * static_cast<std::size_t>(t) + k]);
      for (int k = 0; k < 3; ++k) mine.push_back(dir_[3 * static_cast<std::size_t>(t) + k]);
      mine.push_back(static_cast<double>(state_[static_cast<std::size_t>(t)]));
    }
    const std::vector<double> all = comm_.allgatherv(mine);
    for (std::size_t k = 0; k < all_tri_.size(); ++k) {
      const std::size_t t = static_cast<std::size_t>(all_tri_[k]);
      const double* a = &all[9 * k];
      for (int i = 0; i < 3; ++i) stretch_[3 * t + i] = a[i];
      for (int i = 0; i < 2; ++i) stress_[2 * t + i] = a[3 + i];
      for (int i = 0; i < 3; ++i) dir_[3 * t + i] = a[5 + i];
      state_[t] = static_cast<std::uint8_t>(a[8]);
    }
  }
  bool distributed() const { return distributed_; }
  std::ptrdiff_t n_active_triangles() const { return distributed_ ? static_cast<std::ptrdiff_t>(active_.size()) : n_tri_; }

  /// Sum of the membrane forces on the given nodes (in the given order; a repeated id counts
  /// twice), out[3] overwritten. With the nodes clamped to a rigid platen (the end rings) this
  /// is the force the membrane puts on the platen through the clamp.
  void resultant_force(const std::int32_t* nodes, std::ptrdiff_t n, double* out) const {
    out[0] = out[1] = out[2] = 0.0;
    for (std::ptrdiff_t k = 0; k < n; ++k) {
      if (nodes[k] < 0 || nodes[k] >= n_nodes_)
        throw std::invalid_argument("membrane: resultant_force of node " + std::to_string(nodes[k]) + " outside [0, " + std::to_string(n_nodes_) + ")");
      node_force(nodes[k], out);
    }
  }

  /// Stored energy of the last update, sum_t t0 A0 W [J] (deterministic sum).
  double stored_energy() const { return core::deterministic_sum(energy_.data(), n_tri_); }

  /// Lumped masses rho t0 A0 / 3 per vertex, summed per node over its triangles in triangle
  /// order; zero for nodes not on the membrane [kg], size n_nodes.
  std::vector<double> lumped_mass() const {
    std::vector<double> m(static_cast<std::size_t>(n_nodes_), 0.0);
    for (std::ptrdiff_t t = 0; t < n_tri_; ++t)
      for (int k = 0; k < 3; ++k) m[static_cast<std::size_t>(tri_[static_cast<std::size_t>(3 * t + k)])] += element_mass(t);
    return m;
  }

  /// Per triangle, the largest eigenvalue of M_e^-1 K_e [1/s^2]: K_e the reference (C = I)
  /// tangent stiffness of the plain law, CST with the plane-stress D of E = 3 mu0, nu = 1/2;
  /// M_e = diag(rho t0 A0/3) per vertex (the element's own share of the lumped mass). By Irons'
  /// theorem max_t of it bounds omega_max^2 of the assembled membrane (any extra mass at a node
  /// only lowers it). Out-of-plane stiffness is zero at the stress-free reference. See
  /// docs/membrane.md for how far it is from the true value, and from the stiffening at stretch.
  std::vector<double> element_omega2() const {
    double D[9];
    reference_tangent(initial_shear_modulus(terms_), D);
    const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> Dm(D);
    std::vector<double> out(static_cast<std::size_t>(n_tri_), 0.0);
#pragma omp parallel for schedule(static) if (n_tri_ > kParallelMin)
    for (std::ptrdiff_t t = 0; t < n_tri_; ++t) {
      const double a = minv_[3 * t], b = minv_[3 * t + 1], d = minv_[3 * t + 2];
      const double g[3][2] = {{-a, -(b + d)}, {a, b}, {0.0, d}};  // dN_k/dX in the local frame (rows of Dm^-1)
      Eigen::Matrix<double, 3, 6> B = Eigen::Matrix<double, 3, 6>::Zero();
      for (int k = 0; k < 3; ++k) {
        B(0, 2 * k) = g[k][0];
        B(1, 2 * k + 1) = g[k][1];
        B(2, 2 * k) = g[k][1];
        B(2, 2 * k + 1) = g[k][0];
      }
      const Eigen::Matrix<double, 6, 6> K = (params_.thickness * area0_[t]) * (B.transpose() * Dm * B);
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(K, Eigen::EigenvaluesOnly);
      out[t] = es.eigenvalues().maxCoeff() / element_mass(t);
    }
    return out;
  }

  /// max_t element_omega2(); dt_crit = 2 / sqrt(omega2_bound()).
  double omega2_bound() const {
    const std::vector<double> w = element_omega2();
    return w.empty() ? 0.0 : *std::max_element(w.begin(), w.end());
  }

  // --- The force-term protocol (core/term.hpp) ------------------------------------------------
  const char* name() const override { return "membrane"; }
  std::ptrdiff_t term_nodes() const override { return n_nodes_; }
  void compute(const core::StepState& s) override {
    std::ptrdiff_t bad = update(s.x);
    if (distributed_) bad = share(bad);
    if (bad >= 0)
      throw std::runtime_error("membrane: triangle " + std::to_string(bad) + " could not be evaluated at step " + std::to_string(s.step) +
                               " (non-finite positions, or zero area under the plain law): the time step is too large or the membrane is crushed");
  }
  core::GatherView forces() const override {
    return distributed_ ? core::GatherView{&node_table_, node_force_.data(), 1.0} : core::GatherView{&gather_, slot_.data(), 1.0};
  }
  core::TermEnergy energy() const override { return {0.0, stored_energy(), 0.0, 0.0}; }
  bool on_bulk_nodes() const override { return false; }
  // Checkpoints: the output of the last update (forces are read before the next compute).
  // On MPI ranks also the node forces every rank received (they are this rank's slots and the
  // others' sums).
  void save(core::Archive& a) const override {
    a.tag("membrane", n_tri_);
    for (const auto* v : {&slot_, &energy_, &stretch_, &stress_, &dir_}) a.put(*v);
    a.put(state_);
    a.tag("membrane_ranks", distributed_ ? comm_.size() : 1);
    if (distributed_) a.put(node_force_);
  }
  void load(core::Archive& a) override {
    a.expect("membrane", n_tri_);
    for (auto* v : {&slot_, &energy_, &stretch_, &stress_, &dir_}) a.get(*v);
    a.get(state_);
    a.expect("membrane_ranks", distributed_ ? comm_.size() : 1);
    if (distributed_) {
      a.get(node_force_);
      if (node_force_.size() != 3 * static_cast<std::size_t>(n_nodes_)) throw std::runtime_error("membrane: the checkpoint's node forces are not this model's");
    }
  }
  /// The element bound with the solver's nodal masses mass[n_nodes]: Irons' theorem holds for
  /// any split of each node's mass among its elements, so triangle t may take the share
  /// m_t,i = element_mass(t) mass[i]/own[i] of node i (own = lumped_mass()); then
  /// omega^2 <= max_t element_omega2(t) / min_i (mass[i]/own[i]). Equals omega2_bound() when the
  /// solver's masses are the membrane's own; extra mass on a node (a clamp) only lowers it.
  double omega2_bound(const double* mass) const override {
    const std::vector<double> w = element_omega2(), own = lumped_mass();
    double out = 0.0;
    for (std::ptrdiff_t t = 0; t < n_tri_; ++t) {
      double r = std::numeric_limits<double>::infinity();
      for (int k = 0; k < 3; ++k) {
        const std::size_t n = static_cast<std::size_t>(tri_[static_cast<std::size_t>(3 * t + k)]);
        r = std::min(r, mass[n] / own[n]);
      }
      out = std::max(out, w[static_cast<std::size_t>(t)] / r);
    }
    return out;
  }

  // --- Sizes, parameters, reference geometry -----------------------------------------------------
  std::ptrdiff_t n_triangles() const { return n_tri_; }
  std::ptrdiff_t n_nodes() const { return n_nodes_; }
  const Params& params() const { return params_; }
  const std::vector<std::int32_t>& triangles() const { return tri_; }   ///< [tri][3]
  const std::vector<double>& reference_area() const { return area0_; }  ///< [tri] A0 [m^2]
  const core::SlotGather& gather() const { return gather_; }

  // --- Output of the last update, per triangle ---------------------------------------------------
  const std::vector<double>& slot_forces() const { return slot_; }  ///< [tri][3 nodes][3] -dU/dx [N]
  const std::vector<double>& energies() const { return energy_; }   ///< [tri] t0 A0 W [J]
  /// [tri][3]: lambda1 >= lambda2 (principal stretches of the surface) and lambda3 (thickness
  /// stretch of the material: t = t0 lambda3; lambda1^(-1/2) where wrinkled, 1 where slack).
  const std::vector<double>& stretch() const { return stretch_; }
  /// [tri][2]: principal Cauchy stresses along lambda1, lambda2 [Pa] (true stress in the
  /// material; the force per current length is sigma t0 lambda3).
  const std::vector<double>& stress() const { return stress_; }
  const std::vector<double>& direction() const { return dir_; }        ///< [tri][3] current unit vector along lambda1
  const std::vector<std::uint8_t>& state() const { return state_; }    ///< [tri] membrane::State

 private:
  double element_mass(std::ptrdiff_t t) const { return params_.density * params_.thickness * area0_[static_cast<std::size_t>(t)] / 3.0; }

  // MPI ranks, after update(): this rank's nodes' forces (each from zero in slot order, as one
  // process sums them), its triangles' energies and its worst triangle go to every rank in one
  // allgather; returns the lowest bad triangle of all ranks (-1: none), so that all ranks fail alike.
  std::ptrdiff_t share(std::ptrdiff_t bad) {
    std::vector<double>& mine = share_buffer_;  // kept: no allocation per step on this side
    mine.clear();
    mine.push_back(static_cast<double>(bad));
    for (const std::int32_t n : own_nodes_) {
      double f[3] = {0.0, 0.0, 0.0};
      gather_.add_node_force(n, slot_.data(), f);
      mine.insert(mine.end(), f, f + 3);
    }
    for (const std::int32_t t : own_tri_) mine.push_back(energy_[static_cast<std::size_t>(t)]);
    const std::vector<double> all = comm_.allgatherv(mine);
    std::ptrdiff_t worst = -1;
    std::size_t at = 0, node = 0, tri = 0;
    for (int r = 0; r < comm_.size(); ++r) {
      const std::ptrdiff_t b = static_cast<std::ptrdiff_t>(all[at++]);
      if (b >= 0 && (worst < 0 || b < worst)) worst = b;
      for (int k = 0; k < node_count_[static_cast<std::size_t>(r)]; ++k, ++node)
        for (int i = 0; i < 3; ++i) node_force_[3 * static_cast<std::size_t>(all_nodes_[node]) + i] = all[at++];
      for (int k = 0; k < tri_count_[static_cast<std::size_t>(r)]; ++k, ++tri) energy_[static_cast<std::size_t>(all_tri_[tri])] = all[at++];
    }
    return worst;
  }

  Params params_;
  Terms terms_;
  std::ptrdiff_t n_tri_ = 0, n_nodes_ = 0;
  std::vector<std::int32_t> tri_;  // [tri][3]
  std::vector<double> minv_;       // [tri][3] Dm^-1 = [[a, b], [0, d]] as (a, b, d) [1/m]
  std::vector<double> area0_;      // [tri] reference area [m^2]
  core::SlotGather gather_;        // node -> slots 3 tri + k, increasing
  std::vector<double> slot_;       // [tri][3][3]
  std::vector<double> energy_;     // [tri]
  std::vector<double> stretch_;    // [tri][3]
  std::vector<double> stress_;     // [tri][2]
  std::vector<double> dir_;        // [tri][3]
  std::vector<std::uint8_t> state_;  // [tri]
  // MPI ranks (set_partition)
  parallel::Communicator comm_;
  bool distributed_ = false;
  std::vector<std::int32_t> active_;               // the triangles computed here (a vertex owned), increasing
  std::vector<std::int32_t> own_nodes_, own_tri_;  // this rank's nodes; the triangles it reports
  std::vector<std::int32_t> all_nodes_, all_tri_;  // every rank's, in rank order
  std::vector<int> node_count_, tri_count_;        // [rank] their counts
  std::vector<double> node_force_;                 // [node][3] the membrane force on every node
  core::SlotGather node_table_;                    // one slot per membrane node, over node_force_
  std::vector<double> share_buffer_;               // this rank's part of the step's allgather
};

}  // namespace fdem::membrane
