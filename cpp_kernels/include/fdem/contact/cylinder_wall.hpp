// fdem::contact::CylinderWall — a rigid, frictionless cylindrical wall around the vertical axis
// through (cx, cy), radius R, holding the particles inside: the rigid container of the sample
// preparation (paper Sect. 4.1, compaction "inside a cylinder"), a core::ForceTerm.
// A penalty on the particles' surface nodes: U = sum_n 1/2 k a_n <r_n - R>^2 (r_n the node's
// distance from the axis, a_n its tributary area of the particle surface, k [Pa/m]);
// f_n = -dU/dx_n = -k a_n <r_n - R> e_r, exactly conservative. The wall does not move and does no
// work; its reaction is the sum of the radial forces. Units: SI.
// Errors: set-up throws std::invalid_argument (radius, penalty, axis, node id, area).
// Threads: one slot per node, written by its own iteration; sums in node order.
// Doc: docs/contact.md Sect. 5.
#pragma once
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "fdem/core/deterministic_sum.hpp"
#include "fdem/core/slot_gather.hpp"
#include "fdem/core/term.hpp"

namespace fdem::contact {

class CylinderWall : public core::ForceTerm {
 public:
  std::ptrdiff_t n_nodes = 0;
  std::vector<std::int32_t> nodes;  // the candidate (surface) nodes
  std::vector<double> area;         // their tributary areas [m^2]
  double cx = 0.0, cy = 0.0, radius = 0.0, penalty = 0.0;
  std::vector<double> slot_force;   // [candidate][3]
  std::vector<double> energy_, radial_;
  core::SlotGather gather;

  void setup(const std::int32_t* nodes_, const double* area_, std::ptrdiff_t n, std::ptrdiff_t n_nodes_, double cx_, double cy_,
             double R, double k) {
    if (!(R > 0.0) || !std::isfinite(R)) throw std::invalid_argument("cylinder wall: the radius must be positive, got " + std::to_string(R));
    if (!(k > 0.0) || !std::isfinite(k)) throw std::invalid_argument("cylinder wall: the penalty must be positive, got " + std::to_string(k));
    if (!std::isfinite(cx_) || !std::isfinite(cy_)) throw std::invalid_argument("cylinder wall: the axis must be finite");
    n_nodes = n_nodes_;
    nodes.assign(nodes_, nodes_ + n);
    area.assign(area_, area_ + n);
    for (std::ptrdiff_t j = 0; j < n; ++j) {
      if (nodes[j] < 0 || nodes[j] >= n_nodes) throw std::invalid_argument("cylinder wall: node " + std::to_string(nodes[j]) + " out of range");
      if (!(area[j] >= 0.0) || !std::isfinite(area[j])) throw std::invalid_argument("cylinder wall: node areas must be >= 0");
    }
    cx = cx_;
    cy = cy_;
    radius = R;
    penalty = k;
    slot_force.assign(3 * nodes.size(), 0.0);
    energy_.assign(nodes.size(), 0.0);
    radial_.assign(nodes.size(), 0.0);
    gather.build(n_nodes, nodes.size(), [&](std::size_t s) { return nodes[s]; }, [](std::size_t s) { return 3 * s; },
                 [](std::size_t) { return true; });
  }

  const char* name() const override { return "wall"; }
  std::ptrdiff_t term_nodes() const override { return n_nodes; }

  void compute(const core::StepState& s) override {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(nodes.size());
#pragma omp parallel for schedule(static) if (n > 8192)
    for (std::ptrdiff_t j = 0; j < n; ++j) {
      const double* x = s.x + 3 * static_cast<std::size_t>(nodes[j]);
      const double dx = x[0] - cx, dy = x[1] - cy;
      const double r = std::sqrt(dx * dx + dy * dy);
      const double pen = r - radius;
      double* f = &slot_force[3 * static_cast<std::size_t>(j)];
      if (pen > 0.0) {
        const double q = penalty * area[j] * pen;  // |f|
        f[0] = -q * dx / r;
        f[1] = -q * dy / r;
        f[2] = 0.0;
        energy_[j] = 0.5 * q * pen;
        radial_[j] = q;
      } else {
        f[0] = f[1] = f[2] = 0.0;
        energy_[j] = radial_[j] = 0.0;
      }
    }
  }

  core::GatherView forces() const override { return {&gather, slot_force.data(), 1.0}; }
  core::TermEnergy energy() const override {
    return {0.0, core::deterministic_sum(energy_.data(), static_cast<std::ptrdiff_t>(energy_.size())), 0.0, 0.0};
  }
  void save(core::Archive& a) const override {
    a.tag("wall", static_cast<std::int64_t>(nodes.size()));
    a.put(slot_force);
    a.put(energy_);
    a.put(radial_);
    a.put(radius);
  }
  void load(core::Archive& a) override {
    a.expect("wall", static_cast<std::int64_t>(nodes.size()));
    a.get(slot_force);
    a.get(energy_);
    a.get(radial_);
    a.get(radius);
  }
  /// Sum of the radial forces of the wall on the particles at the last compute [N].
  double radial_force() const { return core::deterministic_sum(radial_.data(), static_cast<std::ptrdiff_t>(radial_.size())); }
  /// Nodes in contact at the last compute.
  std::ptrdiff_t touching() const {
    std::ptrdiff_t k = 0;
    for (double q : radial_) k += q > 0.0;
    return k;
  }
  double omega2_bound(const double* mass) const override {
    double w = 0.0;
    for (std::size_t j = 0; j < nodes.size(); ++j) w = std::max(w, penalty * area[j] / mass[nodes[j]]);
    return w;
  }
  // The bound's model as an operator: an isotropic grounded spring penalty * area per node
  // (a majorant of the radial one).
  bool add_stiffness(const double* v, double* Kv) const override {
    for (std::size_t j = 0; j < nodes.size(); ++j)
      for (int i = 0; i < 3; ++i) Kv[3 * static_cast<std::size_t>(nodes[j]) + i] += penalty * area[j] * v[3 * static_cast<std::size_t>(nodes[j]) + i];
    return true;
  }
};

}  // namespace fdem::contact
