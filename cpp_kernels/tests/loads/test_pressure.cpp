// Tests of the follower pressure load, cpp_kernels/include/fdem/loads/pressure.hpp: on a closed
// triangulated surface the vertex forces -(p/3) A n are -p dV/dx (finite differences), sum to
// zero with zero torque, do no work in rigid motions, and do the work -p dV of an expansion.
#include "fdem/loads/pressure.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

namespace fl = fdem::loads;

namespace {

// The surface of the box [0, a] x [0, b] x [0, c]: 8 nodes, 12 triangles, normals outward.
struct Box {
  std::vector<double> X;
  std::vector<std::int32_t> tri;
  Box(double a, double b, double c) {
    for (int k = 0; k < 8; ++k) {
      X.push_back(k & 1 ? a : 0.0);
      X.push_back(k & 2 ? b : 0.0);
      X.push_back(k & 4 ? c : 0.0);
    }
    // faces as quads (outward by the right-hand rule), each split into two triangles
    const int q[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& f : q) {
      tri.insert(tri.end(), {f[0], f[1], f[2], f[0], f[2], f[3]});
    }
  }
  std::ptrdiff_t n() const { return static_cast<std::ptrdiff_t>(X.size() / 3); }
  std::ptrdiff_t nt() const { return static_cast<std::ptrdiff_t>(tri.size() / 3); }
};

fl::FollowerPressure load(const Box& b, double p) {
  fl::FollowerPressure f;
  f.setup(b.tri.data(), b.nt(), b.X.data(), b.n());
  f.set_ramp(0.0, p, p, 0.0);
  return f;
}

std::vector<double> node_forces(fl::FollowerPressure& f, const std::vector<double>& x, double t = 1.0) {
  fdem::core::StepState s;
  s.x = x.data();
  s.t = t;
  f.compute(s);
  std::vector<double> out(x.size(), 0.0);
  const fdem::core::GatherView g = f.forces();
  g.table->add_forces(g.force, out.data(), g.scale);
  return out;
}

}  // namespace

TEST(FollowerPressure, ForcesAreMinusPTimesTheVolumeGradientOnAClosedSurface) {
  const Box b(0.3, 0.2, 0.5);
  EXPECT_NEAR(load(b, 1.0).volume(b.X.data()), 0.3 * 0.2 * 0.5, 1e-16);
  std::mt19937_64 g(3);
  std::uniform_real_distribution<double> u(-0.03, 0.03);
  std::vector<double> x = b.X;
  for (double& v : x) v += u(g);  // a distorted closed surface
  const double p = 2e6;
  fl::FollowerPressure f = load(b, p);
  const std::vector<double> F = node_forces(f, x);
  double worst = 0.0, scale = 0.0;
  for (std::size_t d = 0; d < x.size(); ++d) {
    const double h = 1e-6;
    std::vector<double> xp = x, xm = x;
    xp[d] += h;
    xm[d] -= h;
    const double dV = (f.volume(xp.data()) - f.volume(xm.data())) / (2 * h);
    worst = std::max(worst, std::abs(F[d] + p * dV));
    scale = std::max(scale, std::abs(F[d]));
  }
  EXPECT_LT(worst, 1e-7 * scale);
  // resultant and torque of a uniform pressure on a closed surface vanish
  Eigen::Vector3d R = Eigen::Vector3d::Zero(), M = Eigen::Vector3d::Zero();
  for (std::ptrdiff_t n = 0; n < b.n(); ++n) {
    const Eigen::Vector3d fn(F[3 * n], F[3 * n + 1], F[3 * n + 2]), xn(x[3 * n], x[3 * n + 1], x[3 * n + 2]);
    R += fn;
    M += xn.cross(fn);
  }
  EXPECT_LT(R.norm(), 1e-12 * scale);
  EXPECT_LT(M.norm(), 1e-12 * scale);
}

TEST(FollowerPressure, RigidMotionOfAClosedSurfaceDoesNoWork) {
  const Box b(0.3, 0.2, 0.5);
  const double p = 1e6;
  fl::FollowerPressure f = load(b, p);
  const Eigen::Vector3d axis = Eigen::Vector3d(1.0, 2.0, -0.5).normalized(), v(0.3, -0.1, 0.2);
  const int steps = 500;
  std::vector<double> x(b.X.size());
  for (int k = 0; k <= steps; ++k) {
    const double s = static_cast<double>(k) / steps;
    const Eigen::Matrix3d Q = Eigen::AngleAxisd(2.0 * s, axis).toRotationMatrix();
    for (std::ptrdiff_t n = 0; n < b.n(); ++n) {
      const Eigen::Vector3d y = Q * Eigen::Vector3d(b.X[3 * n], b.X[3 * n + 1], b.X[3 * n + 2]) + s * v;
      for (int i = 0; i < 3; ++i) x[3 * n + i] = y[i];
    }
    node_forces(f, x, s);
  }
  std::printf("[ measured ] pressure on a closed box rotated by 2 rad and moved in %d steps: W / (p V) = %.1e\n", steps,
              f.work() / (p * 0.03));
  EXPECT_LT(std::abs(f.work()), 1e-13 * p * 0.03);
}

TEST(FollowerPressure, WorkOfAnExpansionIsMinusPDeltaVAndTheRampIsSmooth) {
  const Box b(0.3, 0.2, 0.5);
  const double p = 1e6;
  fl::FollowerPressure f = load(b, p);
  const int steps = 1000;
  std::vector<double> x(b.X.size());
  double V0 = 0.0, V1 = 0.0;
  for (int k = 0; k <= steps; ++k) {
    const double s = static_cast<double>(k) / steps;
    // a non-uniform, non-affine expansion: each node moves on its own path
    for (std::ptrdiff_t n = 0; n < b.n(); ++n)
      for (int i = 0; i < 3; ++i) x[3 * n + i] = b.X[3 * n + i] * (1.0 + 0.1 * s + 0.02 * std::sin(3.0 * s + n + i));
    if (k == 0) V0 = f.volume(x.data());
    node_forces(f, x, s);
  }
  V1 = f.volume(x.data());
  const double expected = -p * (V1 - V0);
  std::printf("[ measured ] expansion in %d steps: W / (-p dV) - 1 = %.1e\n", steps, f.work() / expected - 1);
  EXPECT_NEAR(f.work() / expected, 1.0, 1e-6);  // trapezoidal: O(1/steps^2)
  // the ramp: p_from at the start, p_to after, half-way at the middle, C1 at both ends
  f.set_ramp(1.0, 0.0, 4.0, 2.0);
  EXPECT_EQ(f.pressure(0.5), 0.0);
  EXPECT_EQ(f.pressure(3.5), 4.0);
  EXPECT_NEAR(f.pressure(2.0), 2.0, 1e-15);
  EXPECT_NEAR((f.pressure(1.0 + 1e-4) - f.pressure(1.0)) / 1e-4, 0.0, 1e-3);
}

TEST(FollowerPressure, BadInputIsRefused) {
  fl::FollowerPressure f;
  const double X[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  const std::int32_t bad[3] = {0, 1, 3}, dup[3] = {0, 1, 1};
  EXPECT_THROW(f.setup(bad, 1, X, 3), std::invalid_argument);
  EXPECT_THROW(f.setup(dup, 1, X, 3), std::invalid_argument);
  EXPECT_THROW(f.setup(bad, 0, X, 3), std::invalid_argument);
  const std::int32_t ok[3] = {0, 1, 2};
  f.setup(ok, 1, X, 3);
  EXPECT_THROW(f.set_ramp(0.0, 0.0, 1.0, -1.0), std::invalid_argument);
  EXPECT_THROW(f.setup(ok, 1, X, 3, 0.0), std::invalid_argument);
  EXPECT_THROW(f.setup(ok, 1, X, 3, std::nan("")), std::invalid_argument);
}

// The area factor k: the load of p on k times the triangles' area, every force k times the plain
// one; the pressure reported is p.
TEST(FollowerPressure, AreaFactorScalesTheLoadNotThePressure) {
  const Box b(0.3, 0.2, 0.5);
  const double p = 1e5, k = 0.95;
  fl::FollowerPressure plain = load(b, p);
  fl::FollowerPressure scaled;
  scaled.setup(b.tri.data(), b.nt(), b.X.data(), b.n(), k);
  scaled.set_ramp(0.0, p, p, 0.0);
  const std::vector<double> F0 = node_forces(plain, b.X), F1 = node_forces(scaled, b.X);
  for (std::size_t i = 0; i < F0.size(); ++i) EXPECT_NEAR(F1[i], k * F0[i], 1e-12 * p);
  EXPECT_EQ(scaled.current_pressure(), p);
}


// An open surface whose rim is held (the triaxial membrane between its clamped rings): the box
// without its top face, the 4 rim nodes fixed. Each free vertex's fan of triangles is whole, so
// its load is -p dV/dx and the load is conservative: moving the free nodes around a closed loop
// does no net work (a share handed from a held vertex to a free one would break this).
TEST(FollowerPressure, OnAnOpenSurfaceWithAHeldRimTheWorkAroundAClosedLoopIsZero) {
  Box b(0.3, 0.2, 0.5);
  b.tri.erase(b.tri.begin() + 6, b.tri.begin() + 12);  // the face {4, 5, 7, 6} (z = c): its nodes are the rim
  const double p = 1e6, a = 0.02;
  fl::FollowerPressure f = load(b, p);
  const int steps = 4000;
  std::vector<double> x = b.X;
  double w_max = 0.0;
  for (int k = 0; k <= steps; ++k) {
    const double s = 2.0 * M_PI * k / steps;
    for (int n = 0; n < 4; ++n)  // the free nodes (z = 0), each on its own loop
      for (int i = 0; i < 3; ++i)
        x[3 * n + i] = b.X[3 * n + i] + a * (std::sin(s + n) * std::cos(n + 2.0 * i) + (std::cos(s) - 1.0) * std::sin(1.0 + n * i));
    node_forces(f, x, 1.0);
    w_max = std::max(w_max, std::abs(f.work()));
  }
  std::printf("[ measured ] held rim, closed loop: W = %.2e J, largest |W| on the way %.2e J\n", f.work(), w_max);
  EXPECT_GT(w_max, 1e2);
  EXPECT_LT(std::abs(f.work()), 1e-6 * w_max);
}
