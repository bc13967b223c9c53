// fdem::loads::FollowerPressure — a uniform pressure p(t) on a triangulated surface that follows
// the current geometry (the confining pressure on the membrane of the triaxial test, paper
// Sect. 4.2), a core::ForceTerm.
// Triangles (x0, x1, x2) are oriented so that n = (x1 - x0) x (x2 - x0) / |.| points out of the
// loaded body; every compute gives each vertex -(p/3) A n on the current geometry (on a closed
// surface exactly -p dV/dx). Work, booked at every compute over the interval since the last one:
// W += 1/2 (f_prev + f) . (x - x_prev) over the loaded nodes (zero for rigid motions of a closed
// surface). p(t) rises from p_from at t_start to p_to at t_start + ramp as
// (p_to - p_from)(1 - cos(pi s))/2, s = (t - t_start)/ramp, and is held after.
// On an open surface whose boundary is held (the triaxial membrane's clamped rings) the loads
// on the free vertices are -p dV/dx too, so the load is conservative; a share handed from a held
// vertex to a free one would not be, and pumped energy into the membrane (docs/triaxial.md,
// "Membrane ends").
// The load may act on an area `area_factor` times the triangles' (the membrane's inner face when
// the triangles are its mid-surface): each vertex gets -(p/3) k A n, k the factor.
// Units: p [Pa], x [m], forces [N], work [J]. Errors: set-up and set_ramp throw
// std::invalid_argument naming the problem. Threads: serial sums in a fixed order.
// Doc: docs/architecture.md#a-new-force-term-the-follower-pressure.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "fdem/core/deterministic_sum.hpp"
#include "fdem/core/slot_gather.hpp"
#include "fdem/core/term.hpp"

namespace fdem::loads {

class FollowerPressure : public core::ForceTerm {
 public:
  std::ptrdiff_t n_nodes = 0, n_tri = 0;
  std::vector<std::int32_t> tri;       // [tri][3] node ids
  std::vector<std::int32_t> loaded;    // the nodes that receive a load, increasing
  std::vector<double> slot_force;      // [tri][3 vertices][3]
  core::SlotGather gather;             // node -> its triangle slots

  // The surface tri [n_tri][3] on a layout of n_nodes nodes with reference positions X
  // [n_nodes][3] (for the stiffness bound).
  void setup(const std::int32_t* tri_, std::ptrdiff_t n_tri_, const double* X, std::ptrdiff_t n_nodes_, double area_factor = 1.0) {
    if (n_tri_ < 1) throw std::invalid_argument("pressure: the surface has no triangles");
    if (!(area_factor > 0.0) || !std::isfinite(area_factor))
      throw std::invalid_argument("pressure: the area factor must be a finite number > 0, got " + std::to_string(area_factor));
    area_factor_ = area_factor;
    n_nodes = n_nodes_;
    n_tri = n_tri_;
    tri.assign(tri_, tri_ + 3 * n_tri);
    std::vector<std::uint8_t> on(static_cast<std::size_t>(n_nodes), 0);
    for (std::ptrdiff_t k = 0; k < n_tri; ++k) {
      const std::int32_t* t = &tri[static_cast<std::size_t>(3 * k)];
      for (int a = 0; a < 3; ++a) {
        if (t[a] < 0 || t[a] >= n_nodes) throw std::invalid_argument("pressure: triangle " + std::to_string(k) + " refers to node " + std::to_string(t[a]) + " outside [0, " + std::to_string(n_nodes) + ")");
        on[static_cast<std::size_t>(t[a])] = 1;
      }
      if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) throw std::invalid_argument("pressure: triangle " + std::to_string(k) + " repeats a node");
    }
    loaded.clear();  // the nodes that receive a load
    for (std::ptrdiff_t n = 0; n < n_nodes; ++n)
      if (on[static_cast<std::size_t>(n)]) loaded.push_back(static_cast<std::int32_t>(n));
    slot_force.assign(static_cast<std::size_t>(9 * n_tri), 0.0);
    gather.build(n_nodes, static_cast<std::size_t>(3 * n_tri), [&](std::size_t s) { return tri[s]; }, [](std::size_t s) { return 3 * s; },
                 [](std::size_t) { return true; });
    ref_perimeter_.assign(static_cast<std::size_t>(n_tri), 0.0);
    for (std::ptrdiff_t t = 0; t < n_tri; ++t)
      for (int a = 0; a < 3; ++a) {
        const double* p = X + 3 * tri[3 * t + a];
        const double* q = X + 3 * tri[3 * t + (a + 1) % 3];
        ref_perimeter_[static_cast<std::size_t>(t)] += std::sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
      }
    f_prev_.assign(3 * loaded.size(), 0.0);
    x_prev_.assign(3 * loaded.size(), 0.0);
    has_prev_ = false;
    work_ = 0.0;
  }

  // p rises smoothly from p_from at t_start to p_to over `ramp` seconds, then stays (ramp 0: a
  // step at t_start).
  void set_ramp(double t_start, double p_from, double p_to, double ramp) {
    if (!std::isfinite(t_start) || !std::isfinite(p_from) || !std::isfinite(p_to) || !(ramp >= 0.0) || !std::isfinite(ramp))
      throw std::invalid_argument("pressure: the ramp needs finite times and pressures and a duration >= 0");
    t_start_ = t_start;
    p_from_ = p_from;
    p_to_ = p_to;
    ramp_ = ramp;
  }

  double pressure(double t) const {
    if (t <= t_start_) return p_from_;
    if (ramp_ <= 0.0 || t >= t_start_ + ramp_) return p_to_;
    const double s = (t - t_start_) / ramp_;
    return p_from_ + (p_to_ - p_from_) * 0.5 * (1.0 - std::cos(M_PI * s));
  }

  // Volume enclosed by the surface at positions x (divergence theorem, (1/6) sum x0 . (x1 x x2));
  // for an open surface, the volume of the cone from the origin.
  double volume(const double* x) const {
    std::vector<double> v(static_cast<std::size_t>(n_tri));
    for (std::ptrdiff_t k = 0; k < n_tri; ++k) {
      const double *a = x + 3 * tri[3 * k], *b = x + 3 * tri[3 * k + 1], *c = x + 3 * tri[3 * k + 2];
      v[static_cast<std::size_t>(k)] = (a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) + a[2] * (b[0] * c[1] - b[1] * c[0])) / 6.0;
    }
    return core::deterministic_sum(v.data(), n_tri);
  }

  // --- The force-term protocol ---------------------------------------------------------------
  const char* name() const override { return "pressure"; }
  std::ptrdiff_t term_nodes() const override { return n_nodes; }

  void compute(const core::StepState& s) override {
    const double p = pressure(s.t);
    const double* x = s.x;
#pragma omp parallel for schedule(static) if (n_tri > 4096)
    for (std::ptrdiff_t k = 0; k < n_tri; ++k) {
      const double *a = x + 3 * tri[3 * k], *b = x + 3 * tri[3 * k + 1], *c = x + 3 * tri[3 * k + 2];
      const double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
      const double q = -p * area_factor_ / 6.0;  // -(p/3) k A n per vertex, A n = (e1 x e2)/2
      const double f[3] = {q * (e1[1] * e2[2] - e1[2] * e2[1]), q * (e1[2] * e2[0] - e1[0] * e2[2]), q * (e1[0] * e2[1] - e1[1] * e2[0])};
      double* out = &slot_force[static_cast<std::size_t>(9 * k)];
      for (int v = 0; v < 3; ++v)
        for (int i = 0; i < 3; ++i) out[3 * v + i] = f[i];
    }
    // node forces of the loaded nodes and the work since the last compute
    double w = 0.0;
    for (std::size_t j = 0; j < loaded.size(); ++j) {
      double g[3] = {0.0, 0.0, 0.0};
      gather.add_node_force(loaded[j], slot_force.data(), g);
      const double* xn = x + 3 * static_cast<std::size_t>(loaded[j]);
      for (int i = 0; i < 3; ++i) {
        if (has_prev_) w += 0.5 * (f_prev_[3 * j + i] + g[i]) * (xn[i] - x_prev_[3 * j + i]);
        f_prev_[3 * j + i] = g[i];
        x_prev_[3 * j + i] = xn[i];
      }
    }
    work_ += w;
    has_prev_ = true;
    p_now_ = p;
  }

  core::GatherView forces() const override { return {&gather, slot_force.data(), 1.0}; }
  core::TermEnergy energy() const override { return {work_, 0.0, 0.0, 0.0}; }
  void begin(const core::StepState&) override { work_ = 0.0; }
  void save(core::Archive& a) const override {
    a.tag("pressure", n_tri);
    a.put(slot_force);
    a.put(f_prev_);
    a.put(x_prev_);
    a.put(has_prev_);
    a.put(work_);
    for (double v : {t_start_, p_from_, p_to_, ramp_, p_now_}) a.put(v);
  }
  void load(core::Archive& a) override {
    a.expect("pressure", n_tri);
    a.get(slot_force);
    a.get(f_prev_);
    a.get(x_prev_);
    a.get(has_prev_);
    a.get(work_);
    for (double* v : {&t_start_, &p_from_, &p_to_, &ramp_, &p_now_}) a.get(*v);
  }

  // Load stiffness bound: |d f_vertex / d x| <= (p_max / 6) (sum of two edge lengths) <= p_max
  // perimeter / 3 per triangle (reference lengths), summed over a node's triangles, over its mass.
  double omega2_bound(const double* mass) const override {
    const double p = std::max(std::abs(p_from_), std::abs(p_to_));
    std::vector<double> k(static_cast<std::size_t>(n_nodes), 0.0);
    for (std::ptrdiff_t t = 0; t < n_tri; ++t)
      for (int a = 0; a < 3; ++a) k[static_cast<std::size_t>(tri[3 * t + a])] += p * ref_perimeter_[static_cast<std::size_t>(t)] / 3.0;
    double out = 0.0;
    for (std::int32_t n : loaded) out = std::max(out, k[static_cast<std::size_t>(n)] / mass[n]);
    return out;
  }

  double current_pressure() const { return p_now_; }
  double work() const { return work_; }

 private:
  double area_factor_ = 1.0;            // the loaded area / the triangles' area
  double t_start_ = 0.0, p_from_ = 0.0, p_to_ = 0.0, ramp_ = 0.0, p_now_ = 0.0;
  std::vector<double> f_prev_, x_prev_;  // [loaded node][3] at the last compute
  std::vector<double> ref_perimeter_;
  bool has_prev_ = false;
  double work_ = 0.0;
};

}  // namespace fdem::loads
