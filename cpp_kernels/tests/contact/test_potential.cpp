// Tests of the potential-function contact, cpp_kernels/include/fdem/contact/potential.hpp
// (paper Sect. 2.1; Munjiza 2004 ch. 2). Reference values are computed here independently of the
// header where practical: closed forms for simple geometries, a Monte Carlo integration of the
// same potentials (with its own barycentric code), finite differences of the energy. Lines
// starting with "[ measured ]" print the numbers quoted in docs/contact-potential.md.
#include "fdem/contact/potential.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <random>
#include <vector>

namespace fc = fdem::contact;
using fc::Mat34;
using Eigen::Matrix3d;
using Eigen::Vector3d;
using Eigen::Vector4d;

namespace {

const double kPi = 3.14159265358979323846;

Mat34 corner_tet() {
  Mat34 x;
  x << 0, 1, 0, 0,  //
      0, 0, 1, 0,   //
      0, 0, 0, 1;
  return x;
}

double signed_vol(const Mat34& x) {
  Matrix3d J;
  J << x.col(1) - x.col(0), x.col(2) - x.col(0), x.col(3) - x.col(0);
  return J.determinant() / 6.0;
}

double max_edge(const Mat34& x) {
  double l = 0.0;
  for (int i = 0; i < 4; ++i)
    for (int j = i + 1; j < 4; ++j) l = std::max(l, (x.col(i) - x.col(j)).norm());
  return l;
}

// Entries uniform in [-1, 1] drawn from g (Eigen's Random draws from std::rand, whose state
// depends on the tests run before).
Mat34 random_entries(std::mt19937_64& g) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Mat34 m;
  for (int k = 0; k < 4; ++k)
    for (int d = 0; d < 3; ++d) m(d, k) = u(g);
  return m;
}

// Random tet of reasonable quality around c, size ~ s.
Mat34 random_tet(std::mt19937_64& g, const Vector3d& c, double s) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (;;) {
    Mat34 x;
    for (int k = 0; k < 4; ++k) x.col(k) = c + s * Vector3d(u(g), u(g), u(g));
    const double l = max_edge(x);
    if (std::abs(6.0 * signed_vol(x)) > 0.15 * l * l * l) return x;
  }
}

Matrix3d random_rotation(std::mt19937_64& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 2.0 * kPi);
  const Vector3d axis = Vector3d(n(g), n(g), n(g)).normalized();
  return Eigen::AngleAxisd(u(g), axis).toRotationMatrix();
}

struct Pair {
  Mat34 a, b;
};

// Overlapping pair whose overlap is between lo and hi times the smaller volume.
Pair random_overlapping_pair(std::mt19937_64& g, double lo = 0.01, double hi = 0.9) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), us(0.5, 1.5);
  for (;;) {
    Pair p;
    p.a = random_tet(g, Vector3d::Zero(), 1.0);
    p.b = random_tet(g, 0.9 * Vector3d(u(g), u(g), u(g)), us(g));
    const auto r = fc::tet_tet_contact(p.a, p.b, 1.0);
    const double vmin = std::min(std::abs(signed_vol(p.a)), std::abs(signed_vol(p.b)));
    if (r.in_contact && r.overlap_volume > lo * vmin && r.overlap_volume < hi * vmin) return p;
  }
}

void expect_exact_zero(const fc::TetPairResult& r) {
  EXPECT_FALSE(r.in_contact);
  EXPECT_FALSE(r.degenerate);
  EXPECT_EQ(r.energy, 0.0);
  EXPECT_EQ(r.overlap_volume, 0.0);
  EXPECT_EQ(r.f_a.cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(r.f_b.cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(r.normal.norm(), 0.0);
}

// Independent barycentric coordinates (test-side code).
struct TestBary {
  Eigen::Matrix4d M;  // lambda = M * [x; 1]
  explicit TestBary(const Mat34& x) {
    Eigen::Matrix4d A;
    A.topRows<3>() = x;
    A.row(3).setOnes();
    M = A.inverse();
  }
  Vector4d operator()(const Vector3d& p) const { return M * Vector4d(p(0), p(1), p(2), 1.0); }
  Vector3d grad(int k) const { return M.block<1, 3>(k, 0).transpose(); }
};

struct McEstimate {
  double vol, vol_se, ea, ea_se, eb, eb_se;
  Vector3d fb, fb_se, cp, cp_se;
};

// Monte Carlo over uniform points of tet a: volume of A∩B, eps int phi_a, eps int phi_b, the
// resultant on b eps int (grad phi_b - grad phi_a), and the centroid of A∩B, with standard errors.
McEstimate monte_carlo(const Mat34& xa, const Mat34& xb, double eps, long n, std::uint64_t seed) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const TestBary ba(xa), bb(xb);
  const double va = std::abs(signed_vol(xa));
  double s[8] = {0}, s2[8] = {0};
  Vector3d sx = Vector3d::Zero(), sxx = Vector3d::Zero();
  long cnt = 0;
  for (long i = 0; i < n; ++i) {
    Vector4d l;
    for (int k = 0; k < 4; ++k) l(k) = -std::log(1.0 - u(g));
    l /= l.sum();
    const Vector3d x = xa * l;
    const Vector4d lb = bb(x);
    double v[8] = {0};
    if (lb.minCoeff() >= 0.0) {
      int ia, ib;
      const double pa = 4.0 * l.minCoeff(&ia), pb = 4.0 * lb.minCoeff(&ib);
      const Vector3d f = 4.0 * (bb.grad(ib) - ba.grad(ia));
      v[0] = 1.0;
      v[1] = pa;
      v[2] = pb;
      v[3] = f(0);
      v[4] = f(1);
      v[5] = f(2);
      ++cnt;
      sx += x;
      sxx += x.cwiseProduct(x);
    }
    for (int q = 0; q < 6; ++q) {
      s[q] += v[q];
      s2[q] += v[q] * v[q];
    }
  }
  auto mean = [&](int q) { return s[q] / n; };
  auto se = [&](int q) { return std::sqrt(std::max(0.0, s2[q] / n - mean(q) * mean(q)) / n); };
  McEstimate e;
  e.vol = va * mean(0);
  e.vol_se = va * se(0);
  e.ea = eps * va * mean(1);
  e.ea_se = eps * va * se(1);
  e.eb = eps * va * mean(2);
  e.eb_se = eps * va * se(2);
  for (int d = 0; d < 3; ++d) {
    e.fb(d) = eps * va * mean(3 + d);
    e.fb_se(d) = eps * va * se(3 + d);
  }
  e.cp = sx / double(cnt);
  e.cp_se = ((sxx / double(cnt) - e.cp.cwiseProduct(e.cp)).cwiseMax(0.0) / double(cnt)).cwiseSqrt();
  return e;
}

// Central finite-difference gradient of the pair energy with respect to the 24 coordinates.
void fd_gradient(const Mat34& xa, const Mat34& xb, double eps, double h, Mat34& ga, Mat34& gb) {
  auto U = [&](const Mat34& a, const Mat34& b) { return fc::tet_tet_contact(a, b, eps).energy; };
  for (int k = 0; k < 4; ++k)
    for (int d = 0; d < 3; ++d) {
      Mat34 p = xa, m = xa;
      p(d, k) += h;
      m(d, k) -= h;
      ga(d, k) = (U(p, xb) - U(m, xb)) / (2 * h);
      p = xb;
      m = xb;
      p(d, k) += h;
      m(d, k) -= h;
      gb(d, k) = (U(xa, p) - U(xa, m)) / (2 * h);
    }
}

double rel_err(const Mat34& fa, const Mat34& fb, const Mat34& ga, const Mat34& gb) {
  // f should equal -grad U
  const double num = std::sqrt((fa + ga).squaredNorm() + (fb + gb).squaredNorm());
  const double den = std::sqrt(fa.squaredNorm() + fb.squaredNorm());
  return num / den;
}

Vector3d total_moment(const fc::TetPairResult& r, const Mat34& xa, const Mat34& xb) {
  Vector3d m = Vector3d::Zero();
  for (int k = 0; k < 4; ++k) m += xa.col(k).cross(r.f_a.col(k)) + xb.col(k).cross(r.f_b.col(k));
  return m;
}

// Mirror image of a through the plane of its face opposite node 0 (nodes 1..3 shared bitwise).
Mat34 mirror_through_face0(const Mat34& a) {
  const Vector3d n = (a.col(2) - a.col(1)).cross(a.col(3) - a.col(1)).normalized();
  Mat34 b = a;
  b.col(0) = a.col(0) - 2.0 * (a.col(0) - a.col(1)).dot(n) * n;
  return b;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// No overlap: exactly zero.
// ---------------------------------------------------------------------------------------------

TEST(ContactPotentialTet, FarApartIsExactlyZero) {
  const Mat34 a = corner_tet();
  Mat34 b = a;
  b.row(0).array() += 5.0;
  expect_exact_zero(fc::tet_tet_contact(a, b, 1e9));
}

TEST(ContactPotentialTet, FaceSeparatedButBoxesOverlapIsExactlyZero) {
  // b lies beyond the slanted face x+y+z = 1 of a, its box overlaps a's box.
  const Mat34 a = corner_tet();
  Mat34 b;
  b << 0.6, 1.0, 0.6, 0.6,  //
      0.6, 0.6, 1.0, 0.6,   //
      0.6, 0.6, 0.6, 1.0;
  b.array() -= 0.15;  // nearest vertex at (0.45,0.45,0.45): x+y+z = 1.35 > 1
  expect_exact_zero(fc::tet_tet_contact(a, b, 1e9));
}

TEST(ContactPotentialTet, SharedFaceTouchingAndTinyGapAreExactlyZero) {
  std::mt19937_64 g(11);
  // (position, size): unit tets at the origin; 1 mm tets 1 m away (|x|/h ~ 1e3); 20 mm tets.
  const double setups[3][2] = {{0.0, 1.0}, {1.0, 1e-3}, {-0.3, 0.02}};
  for (const auto& su : setups) {
    for (int t = 0; t < 50; ++t) {
      const Mat34 a = random_tet(g, Vector3d(su[0], 0.7 * su[0], -0.4 * su[0]), su[1]);
      const Mat34 b = mirror_through_face0(a);  // touching along the shared face
      expect_exact_zero(fc::tet_tet_contact(a, b, 1e9));
      expect_exact_zero(fc::tet_tet_contact(b, a, 1e9));
      // separated by 1e-12 of the size along the face normal
      const Vector3d n = (b.col(0) - a.col(0)).normalized();
      Mat34 bg = b;
      bg.colwise() += 1e-12 * su[1] * n;
      expect_exact_zero(fc::tet_tet_contact(a, bg, 1e9));
      // pushed in by 1e-9 of the size: in contact
      Mat34 bp = b;
      bp.colwise() -= 1e-9 * su[1] * n;
      EXPECT_TRUE(fc::tet_tet_contact(a, bp, 1e9).in_contact);
    }
  }
}

TEST(ContactPotentialTet, EdgeAndVertexTouchingAreExactlyZero) {
  // Crossing edges: a's top edge along x at z = 0, b's bottom edge along y at z = gap. No face
  // plane of either tet separates them (only the edge-edge axis does).
  for (double gap : {0.0, 1e-12, 1e-6}) {
    Mat34 a, b;
    a << -1, 1, 0, 0,  //
        0, 0, 1, -1,   //
        0, 0, -1, -1;
    b << 0, 0, 1, -1,  //
        -1, 1, 0, 0,   //
        gap, gap, 1 + gap, 1 + gap;
    expect_exact_zero(fc::tet_tet_contact(a, b, 1e9));
    expect_exact_zero(fc::tet_tet_contact(b, a, 1e9));
  }
  // Shared edge (nodes 0,1 of a), b on the other side; shared vertex.
  const Mat34 a = corner_tet();
  Mat34 b;
  b << 0, 1, 0.3, 0.3,  //
      0, 0, -1, -0.2,   //
      0, 0, -0.2, -1;
  expect_exact_zero(fc::tet_tet_contact(a, b, 1e9));
  Mat34 c;
  c << 0, -1, 0, -0.3,  //
      0, -0.2, -1, -0.4,  //
      0, -0.3, -0.1, -1;
  expect_exact_zero(fc::tet_tet_contact(a, c, 1e9));
}

TEST(ContactPotentialTet, FlatTetIsFlaggedAndGivesZero) {
  const Mat34 a = corner_tet();
  Mat34 b;  // all four nodes in the plane z = 0.3, inside a's bounding box
  b << 0.1, 0.5, 0.1, 0.3,  //
      0.1, 0.1, 0.5, 0.2,   //
      0.3, 0.3, 0.3, 0.3;
  const auto r = fc::tet_tet_contact(a, b, 1.0);
  EXPECT_TRUE(r.degenerate);
  EXPECT_FALSE(r.in_contact);
  EXPECT_EQ(r.f_a.cwiseAbs().maxCoeff(), 0.0);
}

// ---------------------------------------------------------------------------------------------
// Balance, symmetry, invariance.
// ---------------------------------------------------------------------------------------------

TEST(ContactPotentialTet, ForcesBalanceMomentsVanishAndSwapIsSymmetric) {
  std::mt19937_64 g(3);
  double worst_f = 0, worst_m = 0, worst_swap = 0;
  for (int t = 0; t < 200; ++t) {
    const Pair p = random_overlapping_pair(g, 1e-4, 1.0);
    for (auto dist : {fc::NodalDistribution::EnergyConsistent, fc::NodalDistribution::MunjizaSurface}) {
      const auto r = fc::tet_tet_contact(p.a, p.b, 1.0, dist);
      ASSERT_TRUE(r.in_contact);
      ASSERT_FALSE(r.degenerate);
      const double F = r.normal_force;
      const double fscale = std::max(r.f_a.cwiseAbs().maxCoeff(), r.f_b.cwiseAbs().maxCoeff());
      const Vector3d sa = r.f_a.rowwise().sum(), sb = r.f_b.rowwise().sum();
      worst_f = std::max(worst_f, (sa + sb).norm() / fscale);
      EXPECT_LT((sa + sb).norm(), 1e-13 * fscale);
      EXPECT_LT((sb - r.force_b).norm(), 1e-13 * fscale);
      const double L = std::max(max_edge(p.a), max_edge(p.b));
      const double m = total_moment(r, p.a, p.b).norm() / (fscale * L);
      worst_m = std::max(worst_m, m);
      EXPECT_LT(m, 1e-12);
      if (F > 1e-6 * fscale) {
        EXPECT_NEAR(r.normal.norm(), 1.0, 1e-14);
      }
      // swap
      const auto s = fc::tet_tet_contact(p.b, p.a, 1.0, dist);
      const double e = std::max({(s.f_a - r.f_b).cwiseAbs().maxCoeff(),
                                 (s.f_b - r.f_a).cwiseAbs().maxCoeff()}) / fscale;
      worst_swap = std::max(worst_swap, e);
      EXPECT_LT(e, 1e-11);
      // energy: absolute accuracy ~ eps_mach eps_p V (relative eps_mach (h/depth)^2 when shallow)
      const double vmin = std::min(std::abs(signed_vol(p.a)), std::abs(signed_vol(p.b)));
      EXPECT_NEAR(s.energy, r.energy, 1e-14 * vmin);
      EXPECT_NEAR(s.overlap_volume, r.overlap_volume, 1e-12 * r.overlap_volume);
      EXPECT_LT((s.contact_point - r.contact_point).norm(), 1e-12 * L);
      if (F > 1e-6 * fscale) {
        EXPECT_LT((s.normal + r.normal).norm(), 1e-10);
      }
    }
  }
  std::printf("[ measured ] 200 pairs: max |sum f|/max|f| = %.2e, max |moment|/(max|f| L) = %.2e, "
              "max swap difference / max|f| = %.2e\n", worst_f, worst_m, worst_swap);
}

TEST(ContactPotentialTet, RigidMotionOfBothRotatesTheForces) {
  std::mt19937_64 g(5);
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  for (int t = 0; t < 50; ++t) {
    const Pair p = random_overlapping_pair(g);
    const Matrix3d Q = random_rotation(g);
    const Vector3d c(u(g), u(g), u(g));
    const Mat34 a2 = (Q * p.a).colwise() + c, b2 = (Q * p.b).colwise() + c;
    const auto r = fc::tet_tet_contact(p.a, p.b, 2.5);
    const auto s = fc::tet_tet_contact(a2, b2, 2.5);
    ASSERT_TRUE(s.in_contact);
    const double fscale = r.f_a.cwiseAbs().maxCoeff();
    EXPECT_LT((s.f_a - Q * r.f_a).cwiseAbs().maxCoeff(), 1e-11 * fscale);
    EXPECT_LT((s.f_b - Q * r.f_b).cwiseAbs().maxCoeff(), 1e-11 * fscale);
    EXPECT_NEAR(s.energy, r.energy, 1e-11 * r.energy);
    EXPECT_NEAR(s.overlap_volume, r.overlap_volume, 1e-11 * r.overlap_volume);
    EXPECT_LT((s.contact_point - (Q * r.contact_point + c)).norm(), 1e-11);
    EXPECT_LT((s.normal - Q * r.normal).norm(), 1e-9);
  }
}

TEST(ContactPotentialTet, VertexOrderAndOrientationDoNotMatter) {
  std::mt19937_64 g(7);
  for (int t = 0; t < 30; ++t) {
    const Pair p = random_overlapping_pair(g);
    const auto r = fc::tet_tet_contact(p.a, p.b, 1.0);
    // odd permutation of a's nodes (flips the orientation): 0 1 2 3 -> 1 0 2 3
    Mat34 a2 = p.a;
    a2.col(0) = p.a.col(1);
    a2.col(1) = p.a.col(0);
    const auto s = fc::tet_tet_contact(a2, p.b, 1.0);
    const double fscale = r.f_a.cwiseAbs().maxCoeff();
    EXPECT_LT((s.f_a.col(0) - r.f_a.col(1)).norm(), 1e-11 * fscale);
    EXPECT_LT((s.f_a.col(1) - r.f_a.col(0)).norm(), 1e-11 * fscale);
    EXPECT_LT((s.f_a.col(2) - r.f_a.col(2)).norm(), 1e-11 * fscale);
    EXPECT_LT((s.f_b - r.f_b).cwiseAbs().maxCoeff(), 1e-11 * fscale);
    EXPECT_NEAR(s.overlap_volume, r.overlap_volume, 1e-12 * r.overlap_volume);
    EXPECT_NEAR(s.energy, r.energy, 1e-12 * r.energy);
  }
}

// ---------------------------------------------------------------------------------------------
// Energy consistency.
// ---------------------------------------------------------------------------------------------

TEST(ContactPotentialTet, ForceIsMinusGradientOfEnergy) {
  std::mt19937_64 g(17);
  double worst = 0.0, worst_munjiza_min = 1e300, worst_munjiza_max = 0.0;
  for (int t = 0; t < 40; ++t) {
    // alternate shallow and deep overlaps
    const Pair p = (t % 2 == 0) ? random_overlapping_pair(g, 0.002, 0.05) : random_overlapping_pair(g, 0.05, 0.95);
    const double eps = 3.0e7;
    const auto r = fc::tet_tet_contact(p.a, p.b, eps);
    Mat34 ga, gb;
    fd_gradient(p.a, p.b, eps, 1e-6, ga, gb);
    const double e = rel_err(r.f_a, r.f_b, ga, gb);
    worst = std::max(worst, e);
    EXPECT_LT(e, 1e-5) << "configuration " << t;
    const auto m = fc::tet_tet_contact(p.a, p.b, eps, fc::NodalDistribution::MunjizaSurface);
    const double em = rel_err(m.f_a, m.f_b, ga, gb);
    worst_munjiza_min = std::min(worst_munjiza_min, em);
    worst_munjiza_max = std::max(worst_munjiza_max, em);
  }
  std::printf("[ measured ] |f + dU/dx| / |f| over 40 pairs (central FD, h = 1e-6): max %.2e; "
              "Munjiza surface distribution: %.2e .. %.2e\n", worst, worst_munjiza_min, worst_munjiza_max);
  // Munjiza's surface distribution is not the gradient of U for deformable tets ...
  EXPECT_GT(worst_munjiza_min, 1e-3);
}

TEST(ContactPotentialTet, MunjizaDistributionIsConservativeForRigidMotionsOnly) {
  // Power of the forces under independent rigid velocity fields of a and b equals -dU/dt for
  // both distributions; under a volumetric rate of a, only the energy-consistent one matches.
  std::mt19937_64 g(19);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int t = 0; t < 20; ++t) {
    const Pair p = random_overlapping_pair(g);
    const double eps = 1.0;
    const auto r = fc::tet_tet_contact(p.a, p.b, eps);
    const auto m = fc::tet_tet_contact(p.a, p.b, eps, fc::NodalDistribution::MunjizaSurface);
    auto dUds = [&](const Mat34& va, const Mat34& vb) {
      const double h = 1e-6;
      return (fc::tet_tet_contact(p.a + h * va, p.b + h * vb, eps).energy -
              fc::tet_tet_contact(p.a - h * va, p.b - h * vb, eps).energy) / (2 * h);
    };
    auto power = [](const fc::TetPairResult& q, const Mat34& va, const Mat34& vb) {
      return (q.f_a.cwiseProduct(va)).sum() + (q.f_b.cwiseProduct(vb)).sum();
    };
    // rigid velocities v + w x x for each tet
    Mat34 va, vb;
    const Vector3d v1(n(g), n(g), n(g)), w1(n(g), n(g), n(g)), v2(n(g), n(g), n(g)), w2(n(g), n(g), n(g));
    for (int k = 0; k < 4; ++k) {
      va.col(k) = v1 + w1.cross(p.a.col(k));
      vb.col(k) = v2 + w2.cross(p.b.col(k));
    }
    const double d1 = dUds(va, vb);
    const double scale = r.f_a.norm() * va.norm() + r.f_b.norm() * vb.norm();
    EXPECT_NEAR(power(r, va, vb), -d1, 1e-6 * scale);
    EXPECT_NEAR(power(m, va, vb), -d1, 1e-6 * scale);
    // uniform dilatation rate of a about its centroid
    const Vector3d ca = 0.25 * p.a.rowwise().sum();
    Mat34 vd = p.a.colwise() - ca;
    const Mat34 z = Mat34::Zero();
    const double d2 = dUds(vd, z);
    const double s2 = r.f_a.norm() * vd.norm();
    EXPECT_NEAR(power(r, vd, z), -d2, 1e-6 * s2);
    // Munjiza: power differs by eps * Phi_a * tr(grad v) = 3 eps Phi_a
    EXPECT_NEAR(power(m, vd, z) - power(r, vd, z), 3.0 * r.energy_a, 1e-9 * s2);
  }
}

TEST(ContactPotentialTet, ClosedPathWork) {
  // Loop: b translates towards a (cos) while node 0 of a moves radially (sin): a's volume and
  // the overlap vary out of phase. Work of the contact forces around the loop, midpoint rule.
  const Mat34 a0 = corner_tet();
  Mat34 b0 = mirror_through_face0(a0);
  const Vector3d nrm = (a0.col(0) - b0.col(0)).normalized();
  b0.colwise() += 0.12 * nrm;  // initial penetration
  const Vector3d ca = 0.25 * a0.rowwise().sum();
  auto state = [&](double th, Mat34& a, Mat34& b) {
    a = a0;
    a.col(0) += 0.25 * std::sin(th) * (a0.col(0) - ca);
    b = b0;
    b.colwise() += 0.08 * std::cos(th) * nrm;
  };
  for (auto dist : {fc::NodalDistribution::EnergyConsistent, fc::NodalDistribution::MunjizaSurface}) {
    const int nstep = 4000;
    double W = 0.0, Wabs = 0.0;
    for (int i = 0; i < nstep; ++i) {
      const double t0 = 2 * kPi * i / nstep, t1 = 2 * kPi * (i + 1) / nstep;
      Mat34 a_0, b_0, a_1, b_1, am, bm;
      state(t0, a_0, b_0);
      state(t1, a_1, b_1);
      state(0.5 * (t0 + t1), am, bm);
      const auto r = fc::tet_tet_contact(am, bm, 1.0, dist);
      const double dw = (r.f_a.cwiseProduct(a_1 - a_0)).sum() + (r.f_b.cwiseProduct(b_1 - b_0)).sum();
      W += dw;
      Wabs += std::abs(dw);
    }
    const bool ec = dist == fc::NodalDistribution::EnergyConsistent;
    std::printf("[ measured ] closed-loop work / sum|dW| (%s): %.3e\n",
                ec ? "energy-consistent" : "Munjiza surface", W / Wabs);
    if (ec)
      EXPECT_LT(std::abs(W), 1e-6 * Wabs);
    else
      EXPECT_GT(std::abs(W), 1e-3 * Wabs);
  }
}

// ---------------------------------------------------------------------------------------------
// Overlap volumes and integrals.
// ---------------------------------------------------------------------------------------------

TEST(ContactPotentialTet, CoincidentTetsOverlapIsTheTetVolume) {
  std::mt19937_64 g(23);
  for (int t = 0; t < 30; ++t) {
    const Mat34 a = random_tet(g, Vector3d::Zero(), 1.0);
    const double V = std::abs(signed_vol(a));
    const auto r = fc::tet_tet_contact(a, a, 1.0);
    ASSERT_TRUE(r.in_contact);
    EXPECT_NEAR(r.overlap_volume, V, 1e-12 * V);
    // int_T phi = V/4 for each tet (phi = 4 min lambda; mean of lambda_i on its sub-tet = 1/16)
    EXPECT_NEAR(r.energy_a, V / 4, 1e-12 * V);
    EXPECT_NEAR(r.energy_b, V / 4, 1e-12 * V);
    EXPECT_LT(r.force_b.norm(), 1e-12 * r.f_a.cwiseAbs().maxCoeff());
    EXPECT_EQ(r.normal.norm(), 0.0);  // no defined direction
    EXPECT_LT((r.contact_point - 0.25 * a.rowwise().sum()).norm(), 1e-12);
    // permuted copy (same point set), and a copy rotated forth and back (rounding-level noise)
    Mat34 b;
    b << a.col(2), a.col(0), a.col(3), a.col(1);
    EXPECT_NEAR(fc::tet_tet_contact(a, b, 1.0).overlap_volume, V, 1e-12 * V);
    const Matrix3d Q = random_rotation(g);
    const Mat34 c = Q.transpose() * (Q * a);
    const auto rc = fc::tet_tet_contact(a, c, 1.0);
    EXPECT_FALSE(rc.degenerate);
    EXPECT_NEAR(rc.overlap_volume, V, 1e-12 * V);
    EXPECT_NEAR(rc.energy, V / 2, 1e-12 * V);
  }
}

TEST(ContactPotentialTet, TetInsideTetOverlapIsTheSmallVolume) {
  std::mt19937_64 g(29);
  for (int t = 0; t < 30; ++t) {
    const Mat34 a = random_tet(g, Vector3d::Zero(), 1.0);
    const Vector3d c = 0.25 * a.rowwise().sum();
    const Mat34 b = ((a.colwise() - c) * 0.3).colwise() + c;  // strictly inside
    const double Vb = std::abs(signed_vol(b));
    const auto r = fc::tet_tet_contact(a, b, 1.0);
    EXPECT_NEAR(r.overlap_volume, Vb, 1e-12 * Vb);
    EXPECT_NEAR(fc::tet_tet_contact(b, a, 1.0).overlap_volume, Vb, 1e-12 * Vb);
    // b scaled by 0.5 about node 0 of a: shares three face planes with a (coplanar faces)
    const Mat34 d = ((a.colwise() - a.col(0)) * 0.5).colwise() + a.col(0);
    const double Vd = std::abs(signed_vol(d));
    EXPECT_NEAR(fc::tet_tet_contact(a, d, 1.0).overlap_volume, Vd, 1e-12 * Vd);
    EXPECT_NEAR(fc::tet_tet_contact(d, a, 1.0).overlap_volume, Vd, 1e-12 * Vd);
    // inner tet: force on it = -eps int grad phi_a (int over b of grad phi_b vanishes)
    EXPECT_LT((r.force_b + r.f_a.rowwise().sum()).norm(), 1e-13 * r.f_a.norm());
  }
}

TEST(ContactPotentialTet, IntegralsAgreeWithMonteCarlo) {
  std::mt19937_64 g(31);
  std::vector<Pair> cases;
  for (int t = 0; t < 6; ++t) cases.push_back(random_overlapping_pair(g, 0.05, 0.9));
  {  // coplanar face, same side: b = a slid within the plane of its face opposite node 3
    Pair p;
    p.a = corner_tet();
    p.b = p.a;
    p.b.colwise() += Vector3d(0.2, 0.1, 0.0);
    cases.push_back(p);
  }
  {  // face-to-face penetration
    Pair p;
    p.a = corner_tet();
    p.b = mirror_through_face0(p.a);
    p.b.colwise() += 0.15 * (p.a.col(0) - p.b.col(0)).normalized();
    cases.push_back(p);
  }
  {  // identical tets, one rotated about its centroid
    Pair p;
    p.a = random_tet(g, Vector3d::Zero(), 1.0);
    const Vector3d c = 0.25 * p.a.rowwise().sum();
    p.b = (Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()).toRotationMatrix() *
           (p.a.colwise() - c)).colwise() + c;
    cases.push_back(p);
  }
  const double eps = 2.0;
  double worst = 0.0;
  for (size_t t = 0; t < cases.size(); ++t) {
    const Pair& p = cases[t];
    const auto r = fc::tet_tet_contact(p.a, p.b, eps);
    const McEstimate mc = monte_carlo(p.a, p.b, eps, 1000000, 1000 + t);
    auto check = [&](double exact, double est, double se, const char* what) {
      const double z = std::abs(exact - est) / se;
      worst = std::max(worst, z);
      EXPECT_LT(z, 5.0) << what << " case " << t << ": exact " << exact << " MC " << est << " +- " << se;
    };
    check(r.overlap_volume, mc.vol, mc.vol_se, "volume");
    check(r.energy_a, mc.ea, mc.ea_se, "eps int phi_a");
    check(r.energy_b, mc.eb, mc.eb_se, "eps int phi_b");
    for (int d = 0; d < 3; ++d) {
      check(r.force_b(d), mc.fb(d), mc.fb_se(d) + 1e-15, "resultant on b");
      check(r.contact_point(d), mc.cp(d), mc.cp_se(d), "centroid");
    }
  }
  std::printf("[ measured ] Monte Carlo (1e6 points, %zu configurations): max |exact - MC| = %.2f "
              "standard errors\n", cases.size(), worst);
}

TEST(ContactPotentialTet, MunjizaSurfaceDistributionMatchesItsSurfaceIntegrals) {
  // Munjiza (2004) Sect. 2.6: the surface of each tet inside the other is loaded by the other's
  // potential, -eps phi_other n dA, shared between the two tets' nodes by their linear shape
  // functions at the same point. Monte Carlo over the faces of both tets, independent of the
  // header's volume-based evaluation of NodalDistribution::MunjizaSurface.
  std::mt19937_64 g(59);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int faces[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};  // face opposite node i
  double worst = 0.0;
  for (int t = 0; t < 4; ++t) {
    const Pair p = random_overlapping_pair(g, 0.05, 0.9);
    const double eps = 1.0;
    const auto r = fc::tet_tet_contact(p.a, p.b, eps, fc::NodalDistribution::MunjizaSurface);
    const TestBary ba(p.a), bb(p.b);
    Mat34 fa = Mat34::Zero(), fb = Mat34::Zero(), va = Mat34::Zero(), vb = Mat34::Zero();
    const long n = 400000;
    for (int side = 0; side < 2; ++side) {
      const Mat34& X = side == 0 ? p.a : p.b;           // surface owner
      const TestBary& oth = side == 0 ? bb : ba;        // whose potential loads it
      for (int f = 0; f < 4; ++f) {
        const Vector3d x0 = X.col(faces[f][0]), x1 = X.col(faces[f][1]), x2 = X.col(faces[f][2]);
        Vector3d nrm = (x1 - x0).cross(x2 - x0);
        const double area = 0.5 * nrm.norm();
        nrm.normalize();
        if (nrm.dot(X.col(f) - x0) > 0) nrm = -nrm;  // outward
        Mat34 sa = Mat34::Zero(), sb = Mat34::Zero(), qa = Mat34::Zero(), qb = Mat34::Zero();
        for (long i = 0; i < n; ++i) {
          double r1 = std::sqrt(u(g)), r2 = u(g);
          const Vector3d x = (1 - r1) * x0 + r1 * (1 - r2) * x1 + r1 * r2 * x2;
          const Vector4d lo = oth(x);
          if (lo.minCoeff() < 0.0) continue;
          const double phi = 4.0 * lo.minCoeff();
          const Vector4d Na = ba(x), Nb = bb(x);
          // traction on the owner: -eps phi n; reaction on the other tet: +eps phi n
          const double so = side == 0 ? -1.0 : 1.0;  // sign for tet a
          for (int k = 0; k < 4; ++k) {
            const Vector3d ca = so * eps * phi * Na(k) * nrm, cb = -so * eps * phi * Nb(k) * nrm;
            sa.col(k) += ca;
            sb.col(k) += cb;
            qa.col(k) += ca.cwiseProduct(ca);
            qb.col(k) += cb.cwiseProduct(cb);
          }
        }
        const Mat34 ma = sa / double(n), mb = sb / double(n);
        fa += area * ma;
        fb += area * mb;
        va += area * area * (qa / double(n) - ma.cwiseProduct(ma)) / double(n);
        vb += area * area * (qb / double(n) - mb.cwiseProduct(mb)) / double(n);
      }
    }
    for (int k = 0; k < 4; ++k)
      for (int d = 0; d < 3; ++d) {
        const double za = std::abs(r.f_a(d, k) - fa(d, k)) / std::sqrt(va(d, k) + 1e-30);
        const double zb = std::abs(r.f_b(d, k) - fb(d, k)) / std::sqrt(vb(d, k) + 1e-30);
        worst = std::max({worst, za, zb});
        EXPECT_LT(za, 5.0) << "pair " << t << " f_a(" << d << "," << k << ")";
        EXPECT_LT(zb, 5.0) << "pair " << t << " f_b(" << d << "," << k << ")";
      }
  }
  std::printf("[ measured ] Munjiza surface distribution vs surface Monte Carlo (4 pairs, 24 "
              "components each): max %.2f standard errors\n", worst);
}

// ---------------------------------------------------------------------------------------------
// Scaling.
// ---------------------------------------------------------------------------------------------

TEST(ContactPotentialTet, ForceIsProportionalToPenalty) {
  std::mt19937_64 g(37);
  for (int t = 0; t < 20; ++t) {
    const Pair p = random_overlapping_pair(g);
    const auto r1 = fc::tet_tet_contact(p.a, p.b, 1.0e6);
    const auto r2 = fc::tet_tet_contact(p.a, p.b, 3.7e6);
    const double s = r1.f_a.cwiseAbs().maxCoeff();
    EXPECT_LT((r2.f_a - 3.7 * r1.f_a).cwiseAbs().maxCoeff(), 1e-14 * 3.7 * s);
    EXPECT_LT((r2.f_b - 3.7 * r1.f_b).cwiseAbs().maxCoeff(), 1e-14 * 3.7 * s);
    EXPECT_NEAR(r2.energy, 3.7 * r1.energy, 1e-14 * 3.7 * r1.energy);
    EXPECT_EQ(r2.overlap_volume, r1.overlap_volume);
  }
}

TEST(ContactPotentialTet, FaceToFaceForceGrowsWithDepthAndMatchesSmallDepthLimit) {
  // b = mirror image of a through a's face 0, pushed into a by delta along the face normal.
  // Small delta: slab of thickness delta over the face, phi_a = 4 z/h, phi_b = 4 (delta-z)/h:
  //   F = 8 eps A_face delta / h,  U = 4 eps A_face delta^2 / h  (+ O(delta/h) relative).
  std::mt19937_64 g(41);
  for (int t = 0; t < 10; ++t) {
    const Mat34 a = random_tet(g, Vector3d::Zero(), 1.0);
    const Mat34 b0 = mirror_through_face0(a);
    const Vector3d n = (a.col(0) - b0.col(0)).normalized();  // from b towards a
    const double area = 0.5 * (a.col(2) - a.col(1)).cross(a.col(3) - a.col(1)).norm();
    const double h = 3.0 * std::abs(signed_vol(a)) / area;
    const double eps = 1e8;
    double prev = 0.0;
    // The force is not monotonic at large depth: for a regular tet it peaks near delta = 0.15 h
    // (docs/contact-potential.md); check growth up to 0.08 h.
    for (double rel : {1e-7, 1e-5, 1e-4, 1e-3, 1e-2, 0.03, 0.05, 0.08}) {
      const double delta = rel * h;
      const Mat34 b = b0.colwise() + delta * n;
      const auto r = fc::tet_tet_contact(a, b, eps);
      ASSERT_TRUE(r.in_contact);
      EXPECT_GT(r.normal_force, prev) << "rel depth " << rel;
      prev = r.normal_force;
      EXPECT_GT(r.normal.dot(-n), 0.99);  // force on b points away from a
      if (rel <= 1e-3) {
        EXPECT_NEAR(r.normal_force, 8 * eps * area * delta / h, 20 * rel * 8 * eps * area * delta / h);
        EXPECT_NEAR(r.energy, 4 * eps * area * delta * delta / h, 20 * rel * 4 * eps * area * delta * delta / h);
        EXPECT_NEAR(r.overlap_volume, area * delta, 20 * rel * area * delta);
        EXPECT_LT(r.normal.cross(n).norm(), 20 * rel);
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Robustness sweep over near-degenerate configurations.
// ---------------------------------------------------------------------------------------------

TEST(ContactPotentialTet, NearDegenerateConfigurationsStayConsistent) {
  std::mt19937_64 g(43);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int ncontact = 0;
  for (int t = 0; t < 3000; ++t) {
    const Mat34 a = random_tet(g, Vector3d::Zero(), 1.0);
    Mat34 b;
    switch (t % 6) {
      case 0:  // coincident with rounding-level noise
        b = a + 1e-15 * random_entries(g);
        break;
      case 1:  // shared face, nodes perturbed at rounding level
        b = mirror_through_face0(a) + 1e-16 * random_entries(g);
        break;
      case 2: {  // a node of b on a face of a, b otherwise inside or outside
        const Vector4d l = Vector4d(0.0, std::abs(u(g)), std::abs(u(g)), std::abs(u(g)));
        b = random_tet(g, Vector3d::Zero(), 0.7);
        b.col(0) = a * (l / l.sum());
        break;
      }
      case 3: {  // b slid within a face plane of a
        b = a;
        const Vector3d e1 = a.col(2) - a.col(1), e2 = a.col(3) - a.col(1);
        b.colwise() += 0.3 * u(g) * e1 + 0.3 * u(g) * e2;
        break;
      }
      case 4: {  // shared edge, b rotated about it
        const Vector3d axis = (a.col(1) - a.col(0)).normalized();
        const Matrix3d R = Eigen::AngleAxisd(kPi * u(g), axis).toRotationMatrix();
        b = (R * (a.colwise() - a.col(0))).colwise() + a.col(0);
        break;
      }
      default: {  // same node positions in a different order, one node nudged
        b << a.col(3), a.col(1), a.col(0), a.col(2);
        b.col(0) += 1e-9 * Vector3d(u(g), u(g), u(g));
        break;
      }
    }
    const auto r = fc::tet_tet_contact(a, b, 1.0);
    ASSERT_FALSE(r.degenerate) << "case " << t;
    const double vmin = std::min(std::abs(signed_vol(a)), std::abs(signed_vol(b)));
    EXPECT_GE(r.overlap_volume, 0.0);
    EXPECT_LE(r.overlap_volume, vmin * (1 + 1e-12));
    EXPECT_GE(r.energy, 0.0);
    if (r.in_contact) {
      ++ncontact;
      const double fs = std::max(r.f_a.cwiseAbs().maxCoeff(), r.f_b.cwiseAbs().maxCoeff());
      EXPECT_LT((r.f_a.rowwise().sum() + r.f_b.rowwise().sum()).norm(), 1e-12 * fs);
      const auto s = fc::tet_tet_contact(b, a, 1.0);
      EXPECT_NEAR(s.overlap_volume, r.overlap_volume, 1e-12 * vmin);
      EXPECT_NEAR(s.energy, r.energy, 1e-12 * vmin);
    }
  }
  EXPECT_GT(ncontact, 1000);
}

// ---------------------------------------------------------------------------------------------
// Separating axis (tet_separating_axis): the driver's proof that a pair stays apart.
// ---------------------------------------------------------------------------------------------

// Two tets whose nearest features are crossed edges, a gap g apart along e_z, turned so that
// their boxes overlap: no face plane separates them (g < 1), the edge-edge axis R e_z does, by
// exactly g; overlapping (g < 0), none does.
TEST(ContactSeparatingAxis, CrossedEdgesAreSeparatedAlongTheirCrossProduct) {
  const Matrix3d R = Eigen::AngleAxisd(0.7, Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  for (double g : {0.3, 1e-3, 1e-7, -1e-3, -0.3}) {
    Mat34 a, b;
    a << -1, 1, 0, 0,  //
        0, 0, 1, -1,   //
        0, 0, -1, -1;  // top edge along x at z = 0
    b << 0, 0, 1, -1,  //
        -1, 1, 0, 0,   //
        g, g, g + 1, g + 1;  // bottom edge along y at z = g
    a = R * a;
    b = R * b;
    for (int d = 0; d < 3; ++d) ASSERT_GT(a.row(d).maxCoeff(), b.row(d).minCoeff());  // boxes overlap
    Vector3d n;
    const double gap = fc::tet_separating_axis(a, b, n);
    EXPECT_LT(fc::tet_face_separation(a, b), 0.0) << g;  // no face plane separates them
    if (g > 0) {
      EXPECT_NEAR(gap, g, 1e-14) << g;
      EXPECT_NEAR((n - R * Vector3d::UnitZ()).norm(), 0.0, 1e-14);  // from a towards b
      expect_exact_zero(fc::tet_tet_contact(a, b, 1e9));
    } else {
      EXPECT_LE(gap, 0.0) << g;
      EXPECT_TRUE(fc::tet_tet_contact(a, b, 1e9).in_contact) << g;
    }
    Vector3d m;  // swapping the tets flips the axis, the gap stays
    EXPECT_NEAR(fc::tet_separating_axis(b, a, m), gap, 1e-14);
    if (g > 0) EXPECT_NEAR((m + n).norm(), 0.0, 1e-14);
  }
}

// Random pairs near each other, overlapping or not: the axis separates exactly the pairs that do
// not overlap (the separating axis theorem; a band of 1e-12 around touching is left out), and
// its gap bounds the distance from below (no node of b closer to a's nodes along n than the gap).
TEST(ContactSeparatingAxis, SeparatesExactlyThePairsWithoutOverlap) {
  std::mt19937_64 g(2024);
  std::uniform_real_distribution<double> u(-1.0, 1.0), us(0.3, 1.5);
  int apart = 0, overlapping = 0, edge_only = 0;
  for (int t = 0; t < 4000; ++t) {
    const Mat34 a = random_tet(g, Vector3d::Zero(), 1.0);
    const Mat34 b = random_tet(g, 1.2 * Vector3d(u(g), u(g), u(g)), us(g));
    Vector3d n;
    const double gap = fc::tet_separating_axis(a, b, n);
    if (std::abs(gap) < 1e-12) continue;
    const fc::TetPairResult r = fc::tet_tet_contact(a, b, 1.0);
    ASSERT_FALSE(r.degenerate);
    EXPECT_EQ(r.in_contact, gap < 0.0) << t << " gap " << gap;
    if (gap > 0.0) {
      ++apart;
      edge_only += fc::tet_face_separation(a, b) <= 0.0;
      for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) EXPECT_GE((b.col(j) - a.col(i)).norm(), gap * (1.0 - 1e-12));
      EXPECT_GE((n.transpose() * b).minCoeff() - (n.transpose() * a).maxCoeff(), gap * (1.0 - 1e-12));
    } else {
      ++overlapping;
    }
  }
  std::printf("[ measured ] %d pairs apart (%d of them by an edge-edge axis only), %d overlapping\n", apart, edge_only, overlapping);
  EXPECT_GT(apart, 500);
  EXPECT_GT(edge_only, 100);
  EXPECT_GT(overlapping, 500);
}

// ---------------------------------------------------------------------------------------------
// Rigid plane (platen).
// ---------------------------------------------------------------------------------------------

TEST(ContactPotentialPlane, AnalyticCutOfTheCornerTet) {
  // Allowed side z <= 1/2 (normal -e_z): the penetrating part is the corner tet scaled by 1/2
  // at the apex (0,0,1): V = 1/48, centroid (1/8,1/8,5/8), int depth = V (5/8 - 1/2) = 1/384.
  const Mat34 x = corner_tet();
  const double k = 5e9;
  const auto r = fc::tet_plane_contact(x, Vector3d(0, 0, 0.5), Vector3d(0, 0, -1), k);
  ASSERT_TRUE(r.in_contact);
  EXPECT_NEAR(r.penetration_volume, 1.0 / 48, 1e-14);
  EXPECT_NEAR(r.energy, k / 384, 1e-13 * k);
  EXPECT_LT((r.force - Vector3d(0, 0, -k / 48)).norm(), 1e-13 * k);
  EXPECT_LT((r.f.rowwise().sum() - r.force).norm(), 1e-13 * k);
  EXPECT_LT((r.contact_point - Vector3d(1.0 / 8, 1.0 / 8, 5.0 / 8)).norm(), 1e-14);
  // a non-unit normal is normalised
  const auto r2 = fc::tet_plane_contact(x, Vector3d(0, 0, 0.5), Vector3d(0, 0, -7), k);
  EXPECT_NEAR(r2.energy, r.energy, 1e-14 * k);
}

TEST(ContactPotentialPlane, ZeroWhenNotPenetrating) {
  const Mat34 x = corner_tet();
  // touching with a face (z = 0 plane, allowed z >= 0), with a vertex, and separated by 1e-12
  for (const auto& pn : {std::make_pair(Vector3d(0, 0, 0), Vector3d(0, 0, 1)),
                         std::make_pair(Vector3d(0, 0, 1), Vector3d(0, 0, -1)),
                         std::make_pair(Vector3d(0, 0, -1e-12), Vector3d(0, 0, 1)),
                         std::make_pair(Vector3d(1, 0, 0), Vector3d(-1, -1, -1).normalized())}) {
    const auto r = fc::tet_plane_contact(x, pn.first, pn.second, 1e9);
    EXPECT_FALSE(r.in_contact);
    EXPECT_EQ(r.energy, 0.0);
    EXPECT_EQ(r.f.cwiseAbs().maxCoeff(), 0.0);
  }
}

TEST(ContactPotentialPlane, ForceIsMinusGradientAndAlongTheNormal) {
  std::mt19937_64 g(47);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::uniform_real_distribution<double> u(-0.4, 0.9);
  double worst = 0.0;
  int tested = 0;
  while (tested < 40) {
    const Mat34 x = random_tet(g, Vector3d(nd(g), nd(g), nd(g)), 1.0);
    const Vector3d n = Vector3d(nd(g), nd(g), nd(g)).normalized();
    // plane through a point between the lowest and highest node along n
    Eigen::Vector4d h = n.transpose() * x;
    const double p_h = h.minCoeff() + u(g) * (h.maxCoeff() - h.minCoeff());
    const Vector3d p = x.col(0) + (p_h - h(0)) * n;
    const double k = 2e10;
    const auto r = fc::tet_plane_contact(x, p, n, k);
    if (!r.in_contact) continue;
    ++tested;
    const double fs = r.f.cwiseAbs().maxCoeff();
    const Vector3d F = r.f.rowwise().sum();
    EXPECT_LT((F - k * r.penetration_volume * n).norm(), 1e-12 * fs);
    EXPECT_LT(F.cross(n).norm(), 1e-12 * fs);
    Mat34 gfd;
    const double hh = 1e-6;
    for (int c = 0; c < 4; ++c)
      for (int d = 0; d < 3; ++d) {
        Mat34 xp = x, xm = x;
        xp(d, c) += hh;
        xm(d, c) -= hh;
        gfd(d, c) = (fc::tet_plane_contact(xp, p, n, k).energy - fc::tet_plane_contact(xm, p, n, k).energy) / (2 * hh);
      }
    const double e = (r.f + gfd).norm() / r.f.norm();
    worst = std::max(worst, e);
    EXPECT_LT(e, 1e-5);
    // moving the plane by s along n: dU/ds = k |A∩H|, i.e. the platen takes -F
    const double dUds = (fc::tet_plane_contact(x, p + hh * n, n, k).energy -
                         fc::tet_plane_contact(x, p - hh * n, n, k).energy) / (2 * hh);
    EXPECT_NEAR(dUds, r.normal_force, 1e-6 * r.normal_force);
  }
  std::printf("[ measured ] plane contact |f + dU/dx| / |f| over 40 tets: max %.2e\n", worst);
}

TEST(ContactPotentialPlane, FullyPenetratingTet) {
  std::mt19937_64 g(53);
  const Mat34 x = random_tet(g, Vector3d::Zero(), 1.0);
  const Vector3d n(0, 0, 1);
  const Vector3d p(0, 0, 3.0);  // whole tet below z = 3
  const auto r = fc::tet_plane_contact(x, p, n, 1.0);
  const double V = std::abs(signed_vol(x));
  const Vector3d c = 0.25 * x.rowwise().sum();
  EXPECT_NEAR(r.penetration_volume, V, 1e-13 * V);
  EXPECT_NEAR(r.energy, V * (3.0 - c(2)), 1e-12 * V);
  EXPECT_LT((r.contact_point - c).norm(), 1e-13);
  // pressure k d on all faces: f_k = n V/4 - grad N_k V d(c)
  EXPECT_LT((r.f.rowwise().sum() - V * n).norm(), 1e-13);
}
