// fdem::cohesive::Elements — the cohesive interface elements (CIEs) on the interior facets of
// breakable particles, a core::ForceTerm (paper Sect. 2.3): geometry, local frame, nodal
// integration, forces, removal, energies and time-step bound. The point law is cohesive/law.hpp.
// Geometry: CIE c joins the facet of cell A (side 0) to the coincident facet of cell B (side 1)
// through nfn = 3 (P1) or 6 (P2) node pairs, nodes [cie][side][k]; side A's vertices are ordered
// so that (X1 - X0) x (X2 - X0) points from A toward B (fdem.fem.dolfinx_backend.facet_tables).
// Units: SI; tractions are nominal (per unit reference area); energies J.
// Calling rule: update() (compute() for the solver) exactly once per time step, at x_n.
// Removal: a CIE is removed when every point has D = 1, open or closed; its faces are then
// flagged free (contact surface), its forces are zero and its update is skipped.
// Errors: set-up throws std::invalid_argument naming the first bad CIE; update() returns the
// lowest CIE whose mid-surface degenerated (-1 if none). Threads: each CIE writes only its own
// point forces, nodes gather them in a fixed order (core::SlotGather), energies use
// deterministic sums: bitwise the same for any thread count.
// Doc: docs/cohesive-elements.md (#integration, #removal-rule, #time-step, #performance).
#pragma once
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "fdem/cohesive/law.hpp"
#include "fdem/core/deterministic_sum.hpp"
#include "fdem/core/slot_gather.hpp"
#include "fdem/core/term.hpp"
#include "fdem/core/simd.hpp"


namespace fdem::cohesive {

namespace facet {

// Reference coordinates of the nodes of the 6-node triangle (the first 3 are the P1 triangle).
inline void t6_point(int k, double& xi, double& eta) {
  static const double P[6][2] = {{0, 0}, {1, 0}, {0, 1}, {0.5, 0}, {0.5, 0.5}, {0, 0.5}};
  xi = P[k][0];
  eta = P[k][1];
}

// Gradients (d/dxi, d/deta) of the nfn shape functions at (xi, eta): g[j][2].
inline void shape_gradients(int nfn, double xi, double eta, double* g) {
  if (nfn == 3) {
    const double d[3][2] = {{-1, -1}, {1, 0}, {0, 1}};
    for (int j = 0; j < 3; ++j) { g[2 * j] = d[j][0]; g[2 * j + 1] = d[j][1]; }
    return;
  }
  const double L[3] = {1.0 - xi - eta, xi, eta};
  const double dL[3][2] = {{-1, -1}, {1, 0}, {0, 1}};
  for (int a = 0; a < 3; ++a)
    for (int i = 0; i < 2; ++i) g[2 * a + i] = (4.0 * L[a] - 1.0) * dL[a][i];
  const int e[3][2] = {{0, 1}, {1, 2}, {2, 0}};  // edge nodes 3, 4, 5
  for (int m = 0; m < 3; ++m)
    for (int i = 0; i < 2; ++i)
      g[2 * (3 + m) + i] = 4.0 * (L[e[m][0]] * dL[e[m][1]][i] + L[e[m][1]] * dL[e[m][0]][i]);
}

// |a1 x a2| of the map (xi, eta) -> sum_j X_j N_j at (xi, eta), for nodes Xs[j] (3 doubles each).
inline double area_element(int nfn, const double* const* Xs, double xi, double eta) {
  double g[12];
  shape_gradients(nfn, xi, eta, g);
  Eigen::Vector3d a1 = Eigen::Vector3d::Zero(), a2 = Eigen::Vector3d::Zero();
  for (int j = 0; j < nfn; ++j) {
    const Eigen::Map<const Eigen::Vector3d> x(Xs[j]);
    a1 += g[2 * j] * x;
    a2 += g[2 * j + 1] * x;
  }
  return a1.cross(a2).norm();
}

// shape_gradients at the nodes (t6_point) of the 3- and 6-node triangles, [point][node][d/dxi,
// d/deta], as compile-time constants for the hot loop (setup() checks them against
// shape_gradients).
constexpr double kP1Grad[3][3][2] = {{{-1, -1}, {1, 0}, {0, 1}}, {{-1, -1}, {1, 0}, {0, 1}}, {{-1, -1}, {1, 0}, {0, 1}}};
constexpr double kP2Grad[6][6][2] = {
    {{-3, -3}, {-1, 0}, {0, -1}, {4, 0}, {0, 0}, {0, 4}},
    {{1, 1}, {3, 0}, {0, -1}, {-4, -4}, {0, 4}, {0, 0}},
    {{1, 1}, {-1, 0}, {0, 3}, {0, 0}, {4, 0}, {-4, -4}},
    {{-1, -1}, {1, 0}, {0, -1}, {0, -2}, {0, 2}, {0, 2}},
    {{1, 1}, {1, 0}, {0, 1}, {-2, -2}, {2, 2}, {-2, -2}},
    {{-1, -1}, {-1, 0}, {0, 1}, {2, 0}, {2, 0}, {-2, 0}}};
template <int NFN>
constexpr double grad_at(int k, int j, int d) { return NFN == 3 ? kP1Grad[k][j][d] : kP2Grad[k][j][d]; }


// Mid-surface tangents a1 = sum_j dN_j/dxi m_j, a2 = sum_j dN_j/deta m_j at node K: the sums of
// cohesive::Elements::frame over the nonzero gradients only, in the same order (the zero terms
// only add signed zeros, and 0 + y = y for the first term), with the factors +-1 applied as
// additions and subtractions (exact).
template <int NFN, int K, class R>
inline void tangents(const R (*m)[3], R* a1, R* a2) {
  for (int d = 0; d < 2; ++d) {
    R* out = d == 0 ? a1 : a2;
    for (int i = 0; i < 3; ++i) {
      R s = 0.0;
      bool first = true;
#pragma GCC unroll 6
      for (int j = 0; j < NFN; ++j) {
        const double g = grad_at<NFN>(K, j, d);
        if (g == 0.0) continue;
        if (first) s = g == 1.0 ? m[j][i] : (g == -1.0 ? -m[j][i] : R(g) * m[j][i]);
        else s = g == 1.0 ? s + m[j][i] : (g == -1.0 ? s - m[j][i] : s + R(g) * m[j][i]);
        first = false;
      }
      out[i] = s;
    }
  }
}

}  // namespace facet

struct Elements : core::ForceTerm {
  // --- Topology and reference geometry -------------------------------------------------------
  std::ptrdiff_t n_cie = 0;
  std::ptrdiff_t n_nodes = 0;  // nodes of the layout (size of the position arrays / 3)
  int nfn = 0;                 // node pairs = integration points per CIE (3 or 6)
  std::vector<std::int32_t> nodes;  // [cie][side][k]; the index s = (2 cie + side) nfn + k is the force slot
  std::vector<double> weight;       // [cie][k] reference area weight of point k [m^2]
  std::vector<double> area;         // [cie] reference facet area [m^2]
  std::vector<double> dN;           // [k][j][2] shape gradients at the points (mid-surface tangents)
  std::vector<double> ref_normal;   // [cie][k][3] unit normal at the points, reference configuration

  // --- Material (Eq. 2-12) ------------------------------------------------------------------
  cohesive::Params shared;  // kn, ks (Eq. 4-5), tan_phi_i, tan_phi_f, beta, eta, law
  std::vector<double> ft, cohesion, GIc, GIIc;  // [cie] per-CIE strengths and fracture energies

  // --- State ----------------------------------------------------------------------------------
  std::vector<cohesive::State> state;   // [cie][k]
  std::vector<std::uint8_t> broken;     // [cie] 1 = removed (full failure, every point D = 1)
  std::vector<std::uint8_t> free_face;  // [cie][side] 1 = the face is free contact surface
  // [cie] 1 = softened: the damage of one of its points reached kSoftened (or it is removed). A
  // softened CIE no longer holds its cells' neighbours together for the contact exclusion
  // (contact/topology.hpp rule 3): at that point 90 % of its stiffness is gone and the faces
  // hinge about their sounder points, so the cells around its vertices can move into each other
  // and must see each other's contact from then on. Final. The largest point damage, not the
  // mean: a CIE with points at D = (1, 1, 0.6) is a hinge. Why: docs/cohesive-elements.md#removal-rule.
  std::vector<std::uint8_t> softened;
  static constexpr double kSoftened = 0.9;
  std::vector<double> break_time;       // [cie] time of removal [s], -1 while in place
  std::vector<double> psi;              // [cie] stored elastic energy at the last update [J]
  std::vector<double> fracture_energy;  // [cie] cumulative fracture dissipation E_d [J]
  std::vector<double> friction_energy;  // [cie] cumulative friction dissipation E_f [J]
  std::vector<double> point_force;      // [cie][k][3] internal force on side B of the last update [N]; side A: minus
  // Gather table: node -> its force slots s = (2 cie + side) nfn + k in increasing order (the
  // point force of point cie nfn + k, minus on side A).
  core::SlotGather gather_table;

  // Reference geometry. cie_nodes [n_cie][2][nfn], X [n_nodes][3] reference positions.
  void setup(const std::int32_t* cie_nodes, std::ptrdiff_t n_cie_, int nfn_, const double* X, std::ptrdiff_t n_nodes_) {
    if (nfn_ != 3 && nfn_ != 6) throw std::invalid_argument("cohesive elements: a facet has 3 (P1) or 6 (P2) node pairs, got " + std::to_string(nfn_));
    if (n_cie_ < 0) throw std::invalid_argument("cohesive elements: negative count");
    n_cie = n_cie_;
    nfn = nfn_;
    n_nodes = n_nodes_;
    nodes.assign(cie_nodes, cie_nodes + n_cie * 2 * nfn);
    for (std::ptrdiff_t c = 0; c < n_cie; ++c)
      for (int k = 0; k < nfn; ++k) {
        const std::int32_t a = nodes[(2 * c) * nfn + k], b = nodes[(2 * c + 1) * nfn + k];
        if (a < 0 || a >= n_nodes || b < 0 || b >= n_nodes)
          throw std::invalid_argument("cohesive elements: CIE " + std::to_string(c) + " refers to a node outside [0, " + std::to_string(n_nodes) + ")");
        if (a == b) throw std::invalid_argument("cohesive elements: CIE " + std::to_string(c) + " joins node " + std::to_string(a) + " to itself (a continuous layout has no CIEs)");
      }
    dN.assign(static_cast<std::size_t>(nfn * nfn * 2), 0.0);
    for (int k = 0; k < nfn; ++k) {
      double xi, eta;
      facet::t6_point(k, xi, eta);
      facet::shape_gradients(nfn, xi, eta, &dN[static_cast<std::size_t>(k * nfn * 2)]);
      for (int j = 0; j < nfn; ++j)
        for (int d = 0; d < 2; ++d)
          if (dN[static_cast<std::size_t>((k * nfn + j) * 2 + d)] != (nfn == 3 ? facet::kP1Grad[k][j][d] : facet::kP2Grad[k][j][d]))
            throw std::logic_error("cohesive elements: the compile-time facet gradients differ from shape_gradients");
    }
    weight.assign(static_cast<std::size_t>(n_cie * nfn), 0.0);
    ref_normal.assign(static_cast<std::size_t>(n_cie * nfn * 3), 0.0);
    area.assign(static_cast<std::size_t>(n_cie), 0.0);
    std::ptrdiff_t bad = -1;
    std::string why;
#pragma omp parallel for schedule(static)
    for (std::ptrdiff_t c = 0; c < n_cie; ++c) {
      const double* XA[6];
      const double* XB[6];
      for (int k = 0; k < nfn; ++k) {
        XA[k] = X + 3 * nodes[(2 * c) * nfn + k];
        XB[k] = X + 3 * nodes[(2 * c + 1) * nfn + k];
      }
      double* w = &weight[static_cast<std::size_t>(c * nfn)];
      reference_weights(XA, w);
      double A = 0.0;
      for (int k = 0; k < nfn; ++k) A += w[k];
      area[c] = A;
      const double size = std::sqrt(A);
      double gap = 0.0;
      for (int k = 0; k < nfn; ++k)
        for (int i = 0; i < 3; ++i) gap = std::max(gap, std::abs(XA[k][i] - XB[k][i]));
      bool ok = std::isfinite(A) && A > 0.0;
      for (int k = 0; k < nfn; ++k) ok = ok && w[k] > 0.0;
      if (ok) {
        Eigen::Vector3d mid[6];
        for (int k = 0; k < nfn; ++k) mid[k] = Eigen::Map<const Eigen::Vector3d>(XA[k]);
        for (int k = 0; k < nfn; ++k) {
          Eigen::Vector3d nk, s1, s2;
          ok = ok && (nfn == 3 ? frame<3>(mid, k, nk, s1, s2) : frame<6>(mid, k, nk, s1, s2));
          if (!ok) break;
          Eigen::Map<Eigen::Vector3d> dst(&ref_normal[static_cast<std::size_t>(3 * (c * nfn + k))]);
          dst = nk;
        }
      }
      const bool coincide = gap <= 1e-8 * size;
      if (!ok || !coincide) {
#pragma omp critical
        if (bad < 0 || c < bad) {
          bad = c;
          why = !ok ? "has a degenerate facet (area " + std::to_string(A) + " m^2)"
                    : "has node pairs that do not coincide in the reference configuration (gap " + std::to_string(gap) + " m)";
        }
      }
    }
    if (bad >= 0) throw std::invalid_argument("cohesive elements: CIE " + std::to_string(bad) + " " + why);
    build_gather();
    reset_state();
  }

  // Shared penalty and angles, per-CIE strengths and energies (arrays of n_cie). Validates
  // every CIE's parameter set (cohesive::validate) and names the first bad CIE.
  void set_material(const cohesive::Params& p, const double* ft_, const double* c_, const double* GIc_, const double* GIIc_) {
    shared = p;
    ft.assign(ft_, ft_ + n_cie);
    cohesion.assign(c_, c_ + n_cie);
    GIc.assign(GIc_, GIc_ + n_cie);
    GIIc.assign(GIIc_, GIIc_ + n_cie);
    if (n_cie == 0) {  // still check the shared part, with per-CIE values that always pass
      cohesive::Params q = p;
      q.ft = 1.0; q.c = 1.0 + q.tan_phi_i; q.GIc = q.GIIc = 1e300;
      cohesive::validate(q);
    }
    for (std::ptrdiff_t c = 0; c < n_cie; ++c) {
      try {
        cohesive::validate(params(c));
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument("CIE " + std::to_string(c) + ": " + e.what());
      }
    }
  }

  // Virgin state: no damage, no slip, nothing broken, no energy.
  void reset_state() {
    state.assign(static_cast<std::size_t>(n_cie * nfn), cohesive::State{});
    broken.assign(static_cast<std::size_t>(n_cie), 0);
    free_face.assign(static_cast<std::size_t>(2 * n_cie), 0);
    softened.assign(static_cast<std::size_t>(n_cie), 0);
    break_time.assign(static_cast<std::size_t>(n_cie), -1.0);
    psi.assign(static_cast<std::size_t>(n_cie), 0.0);
    fracture_energy.assign(static_cast<std::size_t>(n_cie), 0.0);
    friction_energy.assign(static_cast<std::size_t>(n_cie), 0.0);
    point_force.assign(static_cast<std::size_t>(n_cie * nfn * 3), 0.0);
  }

  cohesive::Params params(std::ptrdiff_t c) const {
    cohesive::Params p = shared;
    p.ft = ft[c];
    p.c = cohesion[c];
    p.GIc = GIc[c];
    p.GIIc = GIIc[c];
    return p;
  }

  // Updates every intact CIE at positions x [n_nodes][3] (time t is recorded as the break
  // time of the CIEs removed now): history, force slots, energies. Returns -1, or the lowest
  // CIE whose mid-surface degenerated (zero tangent or normal), which the caller reports.
  std::ptrdiff_t update(const double* x, double t) {
    return nfn == 3 ? update_n<3>(x, t) : update_n<6>(x, t);
  }

  // The same update, one CIE at a time with the general law at every point (serial): update()
  // must give the same doubles. For tests.
  std::ptrdiff_t update_reference(const double* x, double t) {
    std::ptrdiff_t bad = -1;
    for (std::ptrdiff_t c = 0; c < n_cie; ++c)
      if (!broken[c] && !(nfn == 3 ? update_one<3>(x, c, t) : update_one<6>(x, c, t)) && bad < 0) bad = c;
    return bad;
  }

  // Adds the gathered CIE forces to f [n_nodes][3] (fixed order per node).
  void add_forces(double* f) const { gather_table.add_forces(point_force.data(), f); }

  // Sum of the force slots of node n, added to out[3] (used inside the fused solver sweep).
  void node_force(std::ptrdiff_t n, double* out) const { gather_table.add_node_force(n, point_force.data(), out); }

  // Force of slot (cie, side, k) of the last update [N], out[3].
  void slot_force(std::ptrdiff_t c, int side, int k, double* out) const {
    const double* f = &point_force[static_cast<std::size_t>(3 * (c * nfn + k))];
    for (int i = 0; i < 3; ++i) out[i] = side ? f[i] : -f[i];
  }

  // --- The force-term protocol (core/term.hpp) ----------------------------------------------
  const char* name() const override { return "cohesive"; }
  std::ptrdiff_t term_nodes() const override { return n_nodes; }
  void compute(const core::StepState& s) override {
    const std::ptrdiff_t bad = update(s.x, s.t);
    if (bad >= 0)
      throw std::runtime_error("cohesive element " + std::to_string(bad) + " collapsed (zero mid-surface area) at step " + std::to_string(s.step + 1) + ", t = " + std::to_string(s.t) + " s; reduce the time step or the loading rate");
  }
  core::GatherView forces() const override { return {&gather_table, point_force.data(), -1.0}; }
  core::TermEnergy energy() const override { return {0.0, stored_energy(), fracture_dissipation(), friction_dissipation()}; }
  void save(core::Archive& a) const override {
    a.tag("cohesive", n_cie * nfn);
    a.put(state);
    a.put(broken);
    a.put(free_face);
    a.put(softened);
    a.put(break_time);
    a.put(psi);
    a.put(fracture_energy);
    a.put(friction_energy);
    a.put(point_force);
  }
  void load(core::Archive& a) override {
    a.expect("cohesive", n_cie * nfn);
    a.get(state);
    a.get(broken);
    a.get(free_face);
    a.get(softened);
    a.get(break_time);
    a.get(psi);
    a.get(fracture_energy);
    a.get(friction_energy);
    a.get(point_force);
  }

  // Migration between MPI ranks (docs/parallel.md, "Migration"): the state of single CIEs as
  // records of a fixed size (the members save() writes, one CIE's share of each), and back.
  std::size_t record_bytes() const {
    const std::size_t p = static_cast<std::size_t>(nfn);
    return p * sizeof(cohesive::State) + 4 + 4 * sizeof(double) + 3 * p * sizeof(double);
  }
  /// Appends the records of CIEs idx[0..n) to out.
  void pack_records(const std::int32_t* idx, std::ptrdiff_t n, std::vector<std::uint8_t>& out) const {
    const std::size_t p = static_cast<std::size_t>(nfn), r = record_bytes();
    std::size_t at = out.size();
    out.resize(at + r * static_cast<std::size_t>(n));
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      const std::size_t k = checked(idx[i]);
      auto put = [&](const void* src, std::size_t bytes) {
        std::memcpy(out.data() + at, src, bytes);
        at += bytes;
      };
      put(&state[k * p], p * sizeof(cohesive::State));
      put(&broken[k], 1);
      put(&free_face[2 * k], 2);
      put(&softened[k], 1);
      for (const std::vector<double>* v : {&break_time, &psi, &fracture_energy, &friction_energy}) put(&(*v)[k], sizeof(double));
      put(&point_force[3 * k * p], 3 * p * sizeof(double));
    }
  }
  /// Sets CIEs idx[0..n) from n records (pack_records of CIEs of the same law and point count).
  void unpack_records(const std::uint8_t* in, std::size_t bytes, const std::int32_t* idx, std::ptrdiff_t n) {
    const std::size_t p = static_cast<std::size_t>(nfn), r = record_bytes();
    if (bytes != r * static_cast<std::size_t>(n))
      throw std::invalid_argument("cohesive: " + std::to_string(bytes) + " bytes of records for " + std::to_string(n) + " CIEs of " + std::to_string(r));
    std::size_t at = 0;
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      const std::size_t k = checked(idx[i]);
      auto get = [&](void* dst, std::size_t b) {
        std::memcpy(dst, in + at, b);
        at += b;
      };
      get(&state[k * p], p * sizeof(cohesive::State));
      get(&broken[k], 1);
      get(&free_face[2 * k], 2);
      get(&softened[k], 1);
      for (std::vector<double>* v : {&break_time, &psi, &fracture_energy, &friction_energy}) get(&(*v)[k], sizeof(double));
      get(&point_force[3 * k * p], 3 * p * sizeof(double));
    }
  }

  std::size_t checked(std::int32_t k) const {
    if (k < 0 || k >= n_cie) throw std::invalid_argument("cohesive: no CIE " + std::to_string(k) + " (" + std::to_string(n_cie) + " here)");
    return static_cast<std::size_t>(k);
  }

  double stored_energy() const { return core::deterministic_sum(psi.data(), n_cie); }
  double fracture_dissipation() const { return core::deterministic_sum(fracture_energy.data(), n_cie); }
  double friction_dissipation() const { return core::deterministic_sum(friction_energy.data(), n_cie); }
  std::ptrdiff_t n_broken() const {
    std::ptrdiff_t k = 0;
    for (auto b : broken) k += b;
    return k;
  }
  double broken_area() const {
    double a = 0.0;
    for (std::ptrdiff_t c = 0; c < n_cie; ++c) a += broken[c] ? area[c] : 0.0;
    return a;
  }

  // Bound of the CIE springs' omega^2 for nodal masses mass [n_nodes]: the per-node block bound
  // max_a (2 / m_a) lambda_max(sum_{p at a} S_p), S_p = w_p (k_n n n^T + k_s (I - n n^T)) with
  // the reference normals (undamaged springs: damage only softens). Derivation:
  // docs/cohesive-elements.md#time-step.
  double omega2_bound(const double* mass) const override {
    double out = 0.0;
    for (std::ptrdiff_t n = 0; n < n_nodes; ++n) {
      if (!gather_table.has_slots(n)) continue;
      Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
      for (std::int64_t j = gather_table.ptr[n]; j < gather_table.ptr[n + 1]; ++j) {
        const std::int64_t p = (gather_table.code[j] >> 1) / 3;
        const Eigen::Map<const Eigen::Vector3d> nv(&ref_normal[static_cast<std::size_t>(3 * p)]);
        S += weight[static_cast<std::size_t>(p)] * (shared.ks * Eigen::Matrix3d::Identity() + (shared.kn - shared.ks) * nv * nv.transpose());
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
      es.computeDirect(S, Eigen::EigenvaluesOnly);
      out = std::max(out, 2.0 * es.eigenvalues().maxCoeff() / mass[n]);
    }
    return out;
  }

  // The springs of the bound as an operator (the intact CIEs, undamaged, reference normals):
  // K v += sum_p S_p (v_A - v_B) on side A and its opposite on side B.
  bool add_stiffness(const double* v, double* Kv) const override {
    for (std::ptrdiff_t c = 0; c < n_cie; ++c) {
      if (broken[c]) continue;
      for (int k = 0; k < nfn; ++k) {
        const std::size_t p = static_cast<std::size_t>(c * nfn + k);
        const std::int32_t a = nodes[(2 * c) * nfn + k], b = nodes[(2 * c + 1) * nfn + k];
        const Eigen::Map<const Eigen::Vector3d> nv(&ref_normal[3 * p]), va(v + 3 * a), vb(v + 3 * b);
        const Eigen::Vector3d d = va - vb;
        const Eigen::Vector3d f = weight[p] * (shared.ks * d + (shared.kn - shared.ks) * nv.dot(d) * nv);
        Eigen::Map<Eigen::Vector3d>(Kv + 3 * a) += f;
        Eigen::Map<Eigen::Vector3d>(Kv + 3 * b) -= f;
      }
    }
    return true;
  }

  // The single-spring estimate omega^2 = k A (1/m_a + 1/m_b) of the stiffest interface spring
  // (A its area weight): a lower bound of omega_CIE^2, not a safe step (docs/cohesive-elements.md
  // #time-step); reported for reference.
  double omega2_single_spring(const double* mass) const {
    const double k = std::max(shared.kn, shared.ks);
    double out = 0.0;
    for (std::ptrdiff_t c = 0; c < n_cie; ++c)
      for (int p = 0; p < nfn; ++p) {
        const std::int32_t a = nodes[(2 * c) * nfn + p], b = nodes[(2 * c + 1) * nfn + p];
        out = std::max(out, k * weight[c * nfn + p] * (1.0 / mass[a] + 1.0 / mass[b]));
      }
    return out;
  }

 private:

  void reference_weights(const double* const* XA, double* w) const {
    if (nfn == 3) {
      const Eigen::Map<const Eigen::Vector3d> x0(XA[0]), x1(XA[1]), x2(XA[2]);
      const double A = 0.5 * (x1 - x0).cross(x2 - x0).norm();
      w[0] = w[1] = w[2] = A / 3.0;
      return;
    }
    // P2: hats of the 4 sub-triangles, 3-point rule (exact for straight facets) on each.
    static const int sub[4][3] = {{0, 3, 5}, {3, 1, 4}, {5, 4, 2}, {3, 4, 5}};
    static const double bary[3][3] = {{2.0 / 3, 1.0 / 6, 1.0 / 6}, {1.0 / 6, 2.0 / 3, 1.0 / 6}, {1.0 / 6, 1.0 / 6, 2.0 / 3}};
    for (int k = 0; k < 6; ++k) w[k] = 0.0;
    for (const auto& t : sub) {
      double P[3][2];
      for (int m = 0; m < 3; ++m) facet::t6_point(t[m], P[m][0], P[m][1]);
      for (const auto& b : bary) {
        const double xi = b[0] * P[0][0] + b[1] * P[1][0] + b[2] * P[2][0];
        const double eta = b[0] * P[0][1] + b[1] * P[1][1] + b[2] * P[2][1];
        const double J = facet::area_element(6, XA, xi, eta);
        // sub-triangle area in (xi, eta) is 1/8; rule weight 1/3
        for (int m = 0; m < 3; ++m) w[t[m]] += (1.0 / 24.0) * b[m] * J;
      }
    }
  }

  // Slot s = (2 c + side) nfn + k acts on nodes[s]; its force is that of point c nfn + k,
  // subtracted on side A (0), added on side B (1).
  void build_gather() {
    const std::int64_t m = nfn;
    gather_table.build(n_nodes, nodes.size(), [&](std::size_t s) { return nodes[s]; },
                       [m](std::size_t s) { const std::int64_t c = std::int64_t(s) / (2 * m), k = std::int64_t(s) % m; return 3 * (c * m + k); },
                       [m](std::size_t s) { return (std::int64_t(s) / m) % 2 == 1; });
  }

  // Local frame (n, s1, s2) at point k from the mid-surface points mid[NFN]. False if degenerate.
  template <int NFN>
  bool frame(const Eigen::Vector3d* mid, int k, Eigen::Vector3d& n, Eigen::Vector3d& s1, Eigen::Vector3d& s2) const {
    const double* g = &dN[static_cast<std::size_t>(k * NFN * 2)];
    Eigen::Vector3d a1 = Eigen::Vector3d::Zero(), a2 = Eigen::Vector3d::Zero();
    for (int j = 0; j < NFN; ++j) {
      a1 += g[2 * j] * mid[j];
      a2 += g[2 * j + 1] * mid[j];
    }
    const Eigen::Vector3d nn = a1.cross(a2);
    const double ln = nn.norm(), l1 = a1.norm();
    if (!(ln > 0.0) || !(l1 > 0.0) || !std::isfinite(ln)) return false;
    n = nn / ln;
    s1 = a1 / l1;
    s2 = n.cross(s1);
    return true;
  }

  // The per-CIE update with the general law (frames one by one): update_reference, and the
  // fallback of update_n for a CIE whose frame degenerates, which keeps its exact behaviour (P2:
  // the points before the bad one are updated). Returns false if a frame degenerated.
  template <int NFN>
  bool update_one(const double* x, std::ptrdiff_t c, double t) {
    const cohesive::Params p = params(c);
    const std::int32_t* nA = &nodes[(2 * c) * NFN];
    const std::int32_t* nB = nA + NFN;
    Eigen::Vector3d xa[NFN], xb[NFN], mid[NFN];
    for (int k = 0; k < NFN; ++k) {
      xa[k] = Eigen::Map<const Eigen::Vector3d>(x + 3 * nA[k]);
      xb[k] = Eigen::Map<const Eigen::Vector3d>(x + 3 * nB[k]);
      mid[k] = 0.5 * (xa[k] + xb[k]);
    }
    double* fB = &point_force[static_cast<std::size_t>(3 * c * NFN)];
    const double* w = &weight[static_cast<std::size_t>(c * NFN)];
    cohesive::State* st = &state[static_cast<std::size_t>(c * NFN)];
    double e_psi = 0.0, e_frac = 0.0, e_fric = 0.0, dmax = 0.0;
    bool remove = true;
    Eigen::Vector3d n, s1, s2;
    if constexpr (NFN == 3)
      if (!frame<NFN>(mid, 0, n, s1, s2)) return false;  // flat facet: one frame
    for (int k = 0; k < NFN; ++k) {
      if constexpr (NFN != 3)
        if (!frame<NFN>(mid, k, n, s1, s2)) return false;
      const Eigen::Vector3d d = xb[k] - xa[k];
      const Eigen::Vector3d dl(d.dot(n), d.dot(s1), d.dot(s2));
      const cohesive::Result r = cohesive::detail::update_general(p, st[k], dl);
      const Eigen::Vector3d T = w[k] * (r.t[0] * n + r.t[1] * s1 + r.t[2] * s2);
      for (int i = 0; i < 3; ++i) fB[3 * k + i] = T[i];
      e_psi += w[k] * r.psi;
      e_frac += w[k] * r.d_fracture;
      e_fric += w[k] * r.d_friction;
      remove = remove && r.failed;
      dmax = std::max(dmax, r.D);
    }
    finish_cie(c, t, remove, e_psi, e_frac, e_fric, dmax);
    return true;
  }

  // Removal and energy book-keeping of CIE c after its points' update.
  void finish_cie(std::ptrdiff_t c, double t, bool remove, double e_psi, double e_frac, double e_fric, double dmax = 0.0) {
    if (dmax >= kSoftened || remove) softened[c] = 1;
    if (remove) {  // full failure: the faces join the contact surface
      broken[c] = 1;
      free_face[2 * c] = free_face[2 * c + 1] = 1;
      break_time[c] = t;
      e_frac += e_psi;  // the energy left at removal (see the removal rule); keeps the balance exact
      e_psi = 0.0;
      double* f = &point_force[static_cast<std::size_t>(3 * c * nfn)];
      for (int k = 0; k < 3 * nfn; ++k) f[k] = 0.0;
    }
    psi[c] = e_psi;
    // e_frac, e_fric are never -0 (sums started at +0), so adding a zero changes nothing: skip
    // the read-modify-write of the energy arrays for CIEs that dissipated nothing.
    if (e_frac != 0.0) fracture_energy[c] += e_frac;
    if (e_fric != 0.0) friction_energy[c] += e_fric;
  }

  // All intact CIEs, in blocks of B = 8, in stages (positions -> frames -> local separations and
  // the law's fast path -> the other points and the energies), each stage on pairs of CIEs (V2
  // lanes) so that the dependency chains of neighbouring CIEs overlap. Stage 3 runs the law's
  // fast-path templates (clearly_below_onset, is_virgin, detail::intact_update) on both lanes;
  // stage 4 calls cohesive::update for the other points. Lane by lane this is the arithmetic of
  // update_reference: the same doubles. Doc: docs/cohesive-elements.md#performance.
  template <int NFN>
  std::ptrdiff_t update_n(const double* x, double t) {
    using core::V2;
    using core::M2;
    constexpr int B = 8;                    // CIEs per block
    constexpr int L = B / 2;                // lane pairs per block
    constexpr int NF = NFN == 3 ? 1 : NFN;  // frames per CIE (a flat P1 facet has one)
    const double kn = shared.kn, ks = shared.ks, ks2 = ks * ks, tpi = shared.tan_phi_i, tpf = shared.tan_phi_f;
    const std::ptrdiff_t n_blocks = (n_cie + B - 1) / B;
    std::ptrdiff_t bad = std::numeric_limits<std::ptrdiff_t>::max();
#pragma omp parallel for schedule(static) reduction(min : bad)
    for (std::ptrdiff_t blk = 0; blk < n_blocks; ++blk) {
      const std::ptrdiff_t c0 = blk * B;
      const int nb = static_cast<int>(std::min<std::ptrdiff_t>(B, n_cie - c0));
      // Block arrays [..][b], b = CIE in the block; lanes b >= nb repeat the last CIE and are
      // discarded, as are broken CIEs.
      alignas(16) double DG[NFN][3][B];  // x_B - x_A, global axes
      alignas(16) double A1[NF][3][B], NN[NF][3][B], LN2[NF][B], L12[NF][B];
      alignas(16) double Fn[NF][3][B], F1[NF][3][B], F2[NF][3][B];
      alignas(16) double DL[NFN][3][B], PSI[NFN][B], EPSI[B];
      int ok_bits = 0, fast_bits[NFN] = {};
      std::ptrdiff_t cl[B];
      for (int b = 0; b < B; ++b) cl[b] = c0 + std::min(b, nb - 1);
      // Stage 1: positions, separations, mid-surface tangents and normals.
      for (int j = 0; j < L; ++j) {
        const std::int32_t* n0 = &nodes[static_cast<std::size_t>(2 * cl[2 * j] * NFN)];
        const std::int32_t* n1 = &nodes[static_cast<std::size_t>(2 * cl[2 * j + 1] * NFN)];
        V2 mid[NFN][3];
        for (int k = 0; k < NFN; ++k) {
          const double* xa0 = x + 3 * n0[k];
          const double* xa1 = x + 3 * n1[k];
          const double* xb0 = x + 3 * n0[NFN + k];
          const double* xb1 = x + 3 * n1[NFN + k];
          for (int i = 0; i < 3; ++i) {
            const V2 xa = V2::pair(xa0[i], xa1[i]), xb = V2::pair(xb0[i], xb1[i]);
            mid[k][i] = 0.5 * (xa + xb);
            (xb - xa).store(&DG[k][i][2 * j]);
          }
        }
        V2 a1[NF][3], a2[NF][3];
        tangents_all<NFN>(mid, a1, a2, std::make_integer_sequence<int, NF>{});
        for (int f = 0; f < NF; ++f) {
          const V2* u = a1[f];
          const V2* v = a2[f];
          const V2 m0 = u[1] * v[2] - u[2] * v[1];  // Eigen's cross
          const V2 m1 = u[2] * v[0] - u[0] * v[2];
          const V2 m2 = u[0] * v[1] - u[1] * v[0];
          m0.store(&NN[f][0][2 * j]);
          m1.store(&NN[f][1][2 * j]);
          m2.store(&NN[f][2][2 * j]);
          ((m0 * m0 + m1 * m1) + m2 * m2).store(&LN2[f][2 * j]);
          ((u[0] * u[0] + u[1] * u[1]) + u[2] * u[2]).store(&L12[f][2 * j]);
          for (int i = 0; i < 3; ++i) u[i].store(&A1[f][i][2 * j]);
        }
      }
      // Stage 2: frames (square roots, divisions); ok_bits bit b: CIE b's frames are regular.
      for (int j = 0; j < L; ++j) {
        int ok = 3;
        for (int f = 0; f < NF; ++f) {
          const V2 ln = sqrt(V2::load(&LN2[f][2 * j])), l1 = sqrt(V2::load(&L12[f][2 * j]));
          ok &= core::lanes((ln > 0.0) & (l1 > 0.0) & (ln < std::numeric_limits<double>::infinity()));
          V2 n[3], s1[3];
          for (int i = 0; i < 3; ++i) {
            n[i] = V2::load(&NN[f][i][2 * j]) / ln;
            s1[i] = V2::load(&A1[f][i][2 * j]) / l1;
            n[i].store(&Fn[f][i][2 * j]);
            s1[i].store(&F1[f][i][2 * j]);
          }
          (n[1] * s1[2] - n[2] * s1[1]).store(&F2[f][0][2 * j]);
          (n[2] * s1[0] - n[0] * s1[2]).store(&F2[f][1][2 * j]);
          (n[0] * s1[1] - n[1] * s1[0]).store(&F2[f][2][2 * j]);
        }
        ok_bits |= ok << (2 * j);
      }
      // Stage 3: local separations and the law's fast path for every point (see above); a fast
      // point of a live CIE (in range, intact, regular frame) gets its history and force here.
      for (int j = 0; j < L; ++j) {
        const std::ptrdiff_t ca = cl[2 * j], cb = cl[2 * j + 1];
        const int live = (((ok_bits >> (2 * j)) & 1) && 2 * j < nb && !broken[ca] ? 1 : 0) |
                         (((ok_bits >> (2 * j + 1)) & 1) && 2 * j + 1 < nb && !broken[cb] ? 2 : 0);
        V2 e_psi = 0.0;
        const V2 ftc = V2::pair(ft[ca], ft[cb]), cc = V2::pair(cohesion[ca], cohesion[cb]);
        for (int k = 0; k < NFN; ++k) {
          const int f = NF == 1 ? 0 : k;
          const cohesive::State& sa = state[static_cast<std::size_t>(ca * NFN + k)];
          const cohesive::State& sb = state[static_cast<std::size_t>(cb * NFN + k)];
          V2 d[3], n[3], s1[3], s2[3];
          for (int i = 0; i < 3; ++i) {
            d[i] = V2::load(&DG[k][i][2 * j]);
            n[i] = V2::load(&Fn[f][i][2 * j]);
            s1[i] = V2::load(&F1[f][i][2 * j]);
            s2[i] = V2::load(&F2[f][i][2 * j]);
          }
          const V2 dn = (d[0] * n[0] + d[1] * n[1]) + d[2] * n[2];
          const V2 d1 = (d[0] * s1[0] + d[1] * s1[1]) + d[2] * s1[2];
          const V2 d2 = (d[0] * s2[0] + d[1] * s2[1]) + d[2] * s2[2];
          dn.store(&DL[k][0][2 * j]);
          d1.store(&DL[k][1][2 * j]);
          d2.store(&DL[k][2][2 * j]);
          // the law's fast path on both lanes (the lane form of cohesive::intact_below_onset)
          const M2 below = cohesive::clearly_below_onset(kn * dn, ks2 * (d1 * d1 + d2 * d2), ftc, cc, tpi);
          const M2 virgin = cohesive::is_virgin(V2::pair(sa.initiated ? 1.0 : 0.0, sb.initiated ? 1.0 : 0.0), V2::pair(sa.D, sb.D));
          const int fast = core::lanes(below & virgin);
          fast_bits[k] |= fast << (2 * j);
          const V2 slip_old[2] = {V2::pair(sa.slip[0], sb.slip[0]), V2::pair(sa.slip[1], sb.slip[1])};
          V2 tl[3], psi, sl[2];
          cohesive::detail::intact_update(kn, ks, tpf, dn, d1, d2, slip_old, tl, psi, sl);
          psi.store(&PSI[k][2 * j]);
          const V2 w = V2::pair(weight[static_cast<std::size_t>(ca * NFN + k)], weight[static_cast<std::size_t>(cb * NFN + k)]);
          e_psi = e_psi + w * psi;  // the sum of stage 4, in the same order, for all-fast CIEs
          V2 T[3];
          for (int i = 0; i < 3; ++i) T[i] = w * ((tl[0] * n[i] + tl[1] * s1[i]) + tl[2] * s2[i]);
          for (int l = 0; l < 2; ++l) {
            if (!((fast & live) >> l & 1)) continue;
            const std::ptrdiff_t c = l ? cb : ca;
            cohesive::State& st = state[static_cast<std::size_t>(c * NFN + k)];
            double* fB = &point_force[static_cast<std::size_t>(3 * (c * NFN + k))];
            sl[0].store_lane(l, &st.slip[0]);
            sl[1].store_lane(l, &st.slip[1]);
            dn.store_lane(l, &st.delta_prev[0]);
            d1.store_lane(l, &st.delta_prev[1]);
            d2.store_lane(l, &st.delta_prev[2]);
            for (int i = 0; i < 3; ++i) T[i].store_lane(l, &fB[i]);
          }
        }
        e_psi.store(&EPSI[2 * j]);
      }
      // Stage 4: the points off the fast path call the law; energies and removal.
      int all_fast = (1 << B) - 1;
      for (int k = 0; k < NFN; ++k) all_fast &= fast_bits[k];
      for (int b = 0; b < nb; ++b) {
        const std::ptrdiff_t c = c0 + b;
        if (broken[c]) continue;
        if (!((ok_bits >> b) & 1)) {  // degenerate mid-surface: the reference path, exactly
          if (!update_one<NFN>(x, c, t)) bad = std::min(bad, c);
          continue;
        }
        if ((all_fast >> b) & 1) {  // the common case: done in stage 3
          finish_cie(c, t, false, EPSI[b], 0.0, 0.0);
          continue;
        }
        cohesive::State* st = &state[static_cast<std::size_t>(c * NFN)];
        const double* w = &weight[static_cast<std::size_t>(c * NFN)];
        double* fB = &point_force[static_cast<std::size_t>(3 * c * NFN)];
        double e_psi = 0.0, e_frac = 0.0, e_fric = 0.0, dmax = 0.0;
        bool remove = true;
        for (int k = 0; k < NFN; ++k) {
          if ((fast_bits[k] >> b) & 1) {  // history and force written in stage 3
            e_psi += w[k] * PSI[k][b];
            remove = false;
          } else {
            const int f = NF == 1 ? 0 : k;
            const cohesive::Result r = cohesive::update(params(c), st[k], Eigen::Vector3d(DL[k][0][b], DL[k][1][b], DL[k][2][b]));
            for (int i = 0; i < 3; ++i) fB[3 * k + i] = w[k] * ((r.t[0] * Fn[f][i][b] + r.t[1] * F1[f][i][b]) + r.t[2] * F2[f][i][b]);
            e_psi += w[k] * r.psi;
            e_frac += w[k] * r.d_fracture;
            e_fric += w[k] * r.d_friction;
            remove = remove && r.failed;
            dmax = std::max(dmax, r.D);  // fast-path points are virgin (D = 0)
          }
        }
        finish_cie(c, t, remove, e_psi, e_frac, e_fric, dmax);
      }
    }
    return bad == std::numeric_limits<std::ptrdiff_t>::max() ? -1 : bad;
  }

  template <int NFN, class R, int... K>
  static void tangents_all(const R (*mid)[3], R (*a1)[3], R (*a2)[3], std::integer_sequence<int, K...>) {
    (facet::tangents<NFN, K>(mid, a1[K], a2[K]), ...);
  }
};

}  // namespace fdem::cohesive
