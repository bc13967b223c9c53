// Unit tests of the membrane-particle contact (fdem/membrane/contact.hpp): closest points
// against independent references, forces = -dU/dx by central differences (vertex-triangle both
// ways, edge-edge, the parallel-edge mollifier), equal and opposite forces with zero moment (with
// friction too), the completeness of the search, Coulomb friction and its dissipation, bitwise
// thread independence, the energy of a change of the particle surface, and the time-step bound
// against the true highest frequency.
#include <gtest/gtest.h>
#include <omp.h>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "fdem/membrane/contact.hpp"

using namespace fdem;
using membrane::CoupleKind;
using Vec3 = Eigen::Vector3d;

namespace {

constexpr double kPi = 3.14159265358979323846;

// A uniformly random rotation drawn from g (a normalised 4-vector of normals is a uniform unit
// quaternion): Eigen's UnitRandom draws from std::rand, whose state depends on the tests run before.
Eigen::Matrix3d random_rotation(std::mt19937_64& g) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(g), n(g), n(g), n(g));
  q.normalize();
  return q.toRotationMatrix();
}

// Nodes X (membrane first, then particles), membrane and particle triangles.
struct Scene {
  std::vector<double> X;
  std::vector<std::int32_t> mtri, ptri;
  std::ptrdiff_t n() const { return static_cast<std::ptrdiff_t>(X.size() / 3); }
  std::int32_t add(const Vec3& p) {
    X.insert(X.end(), {p[0], p[1], p[2]});
    return static_cast<std::int32_t>(n() - 1);
  }
  Vec3 node(std::ptrdiff_t k, const std::vector<double>& x) const { return Vec3(x[3 * k], x[3 * k + 1], x[3 * k + 2]); }
};

// nx x ny rectangle [x0, x0 + Lx] x [y0, y0 + Ly] at height z, outward normal +z, alternating diagonals.
void membrane_patch(Scene& s, int nx, int ny, double x0, double y0, double Lx, double Ly, double z) {
  const std::int32_t base = static_cast<std::int32_t>(s.n());
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) s.add(Vec3(x0 + Lx * i / nx, y0 + Ly * j / ny, z));
  auto id = [&](int i, int j) { return base + j * (nx + 1) + i; };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      if ((i + j) % 2 == 0) s.mtri.insert(s.mtri.end(), {a, b, c, a, c, d});
      else s.mtri.insert(s.mtri.end(), {a, b, d, b, c, d});
    }
}

// Cylinder membrane radius R, n_theta x n_z, outward normals, alternating diagonals per column.
void membrane_cylinder(Scene& s, int nt, int nz, double R, double H) {
  const std::int32_t base = static_cast<std::int32_t>(s.n());
  for (int j = 0; j <= nz; ++j)
    for (int i = 0; i < nt; ++i) {
      const double th = 2.0 * kPi * i / nt;
      s.add(Vec3(R * std::cos(th), R * std::sin(th), H * j / nz));
    }
  for (int j = 0; j < nz; ++j)
    for (int i = 0; i < nt; ++i) {
      const int i1 = (i + 1) % nt;
      const int a = base + j * nt + i, b = base + j * nt + i1, c = base + (j + 1) * nt + i1, d = base + (j + 1) * nt + i;
      if (i % 2 == 0) s.mtri.insert(s.mtri.end(), {a, b, c, a, c, d});
      else s.mtri.insert(s.mtri.end(), {a, b, d, b, c, d});
    }
}

// A tet with its 4 faces, oriented outward.
void tet(Scene& s, const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const std::int32_t v[4] = {s.add(a), s.add(b), s.add(c), s.add(d)};
  const int f[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
  const Vec3 ctr = 0.25 * (a + b + c + d);
  for (const auto& q : f) {
    std::int32_t t[3] = {v[q[0]], v[q[1]], v[q[2]]};
    const Vec3 p0 = s.node(t[0], s.X), p1 = s.node(t[1], s.X), p2 = s.node(t[2], s.X);
    if ((p1 - p0).cross(p2 - p0).dot(p0 - ctr) < 0.0) std::swap(t[1], t[2]);
    s.ptri.insert(s.ptri.end(), {t[0], t[1], t[2]});
  }
}

membrane::ContactParams params(double K, double skin, double mu = 0.0) {
  membrane::ContactParams p;
  p.penalty = K;
  p.skin = skin;
  p.buffer = skin;
  p.friction = mu;
  p.kt_ratio = 1.0;
  p.feature_angle = 1.0 * kPi / 180.0;
  return p;
}

membrane::ParticleContact make(const Scene& s, const membrane::ContactParams& p) {
  membrane::ParticleContact c;
  c.setup(s.mtri.data(), static_cast<std::ptrdiff_t>(s.mtri.size() / 3), s.X.data(), s.n(), p);
  c.set_particle_surface(s.ptri.data(), static_cast<std::ptrdiff_t>(s.ptri.size() / 3));
  return c;
}

std::vector<double> compute(membrane::ParticleContact& c, const std::vector<double>& x, const std::vector<double>* v = nullptr, double dt = 0.0) {
  core::StepState st;
  st.x = x.data();
  st.v_half = v ? v->data() : nullptr;
  st.dt = dt;
  c.compute(st);
  std::vector<double> f(x.size(), 0.0);
  const core::GatherView g = c.forces();
  g.table->add_forces(g.force, f.data(), g.scale);
  return f;
}

// max |f + dU/dx| / max |f| over all dofs, central differences with step h (mu = 0).
double fd_error(membrane::ParticleContact& c, const std::vector<double>& x, double h) {
  const std::vector<double> f = compute(c, x);
  double err = 0.0, fmax = 0.0;
  for (std::size_t d = 0; d < x.size(); ++d) {
    std::vector<double> xp = x, xm = x;
    xp[d] += h;
    xm[d] -= h;
    const double fd = -(c.penalty_energy_at(xp.data()) - c.penalty_energy_at(xm.data())) / (2.0 * h);
    err = std::max(err, std::abs(fd - f[d]));
    fmax = std::max(fmax, std::abs(f[d]));
  }
  return err / fmax;
}

std::vector<double> jitter(const std::vector<double>& x, double a, unsigned seed) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-a, a);
  std::vector<double> y = x;
  for (double& v : y) v += u(g);
  return y;
}

// The particle tet below a 4 x 4 patch of 0.04 m at z = 0: its top face just under the
// membrane, slightly tilted, all three couple kinds in contact.
Scene face_scene(double gap) {
  Scene s;
  membrane_patch(s, 4, 4, 0.0, 0.0, 0.04, 0.04, 0.0);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.05, Vec3(1, 2, 0).normalized()).toRotationMatrix();
  const Vec3 o(0.019, 0.021, -gap);
  tet(s, o + R * Vec3(-0.009, -0.006, 0.0), o + R * Vec3(0.010, -0.005, 0.0), o + R * Vec3(0.0, 0.011, 0.0), o + R * Vec3(0.001, 0.0, -0.015));
  return s;
}

// A particle ridge along x just under a membrane strip whose nodes sit on both sides of it,
// far from the flanks and beyond the ridge's ends: only edge-edge couples touch.
Scene ridge_scene() {
  Scene s;
  membrane_patch(s, 2, 1, -0.01, -0.01, 0.02, 0.02, 0.0008);
  // wedge: ridge (-0.05, 0, 0) - (0.05, 0, 0), flanks falling at 60 degrees to y = -+0.01
  const double L = 0.05, w = 0.01, hgt = 0.0173;
  tet(s, Vec3(-L, 0.0, 0.0), Vec3(L, 0.0, 0.0), Vec3(0.0, -w, -hgt), Vec3(0.0, w, -hgt));
  return s;
}

}  // namespace

TEST(MembraneContactGeometry, ClosestPointsMatchIndependentReferences) {
  std::mt19937_64 g(11);
  std::normal_distribution<double> n(0.0, 1.0);
  auto rv = [&]() { return Vec3(n(g), n(g), n(g)); };
  double worst_pt = 0.0, worst_ss = 0.0;
  for (int k = 0; k < 2000; ++k) {
    const Vec3 p = 2.0 * rv(), a = rv(), b = rv(), c = rv();
    double w[3];
    membrane::closest_on_triangle(p, a, b, c, w);
    const double d = (p - (w[0] * a + w[1] * b + w[2] * c)).norm();
    // reference: the plane projection if inside, else the closest of the three edges
    const Vec3 nrm = (b - a).cross(c - a).normalized();
    const Vec3 q = p - nrm.dot(p - a) * nrm;
    const double l1 = (c - b).cross(q - b).dot(nrm), l2 = (a - c).cross(q - c).dot(nrm), l3 = (b - a).cross(q - a).dot(nrm);
    double ref;
    if (l1 >= 0 && l2 >= 0 && l3 >= 0) ref = std::abs(nrm.dot(p - a));
    else {
      ref = std::numeric_limits<double>::infinity();
      const Vec3* V[3] = {&a, &b, &c};
      for (int e = 0; e < 3; ++e) {
        const Vec3 &u = *V[e], &v = *V[(e + 1) % 3];
        const double s = std::clamp((p - u).dot(v - u) / (v - u).squaredNorm(), 0.0, 1.0);
        ref = std::min(ref, (p - u - s * (v - u)).norm());
      }
    }
    EXPECT_GE(w[0], 0.0);
    EXPECT_GE(w[1], 0.0);
    EXPECT_GE(w[2], 0.0);
    EXPECT_NEAR(w[0] + w[1] + w[2], 1.0, 1e-14);
    worst_pt = std::max(worst_pt, std::abs(d - ref) / ref);
    // segments: reference by the exact point-segment distance over 4001 samples of the first,
    // refined by a golden-section search around the best sample
    const Vec3 P = rv(), Q = rv(), A = rv(), B = rv();
    double s, t;
    membrane::closest_on_segments(P, Q, A, B, s, t);
    const double dss = (P + s * (Q - P) - A - t * (B - A)).norm();
    auto seg = [&](double u) {
      const Vec3 X = P + u * (Q - P);
      const double tt = std::clamp((X - A).dot(B - A) / (B - A).squaredNorm(), 0.0, 1.0);
      return (X - A - tt * (B - A)).norm();
    };
    double best = 0.0, bd = seg(0.0);
    for (int i = 1; i <= 4000; ++i) {
      const double u = i / 4000.0, dd = seg(u);
      if (dd < bd) { bd = dd; best = u; }
    }
    double lo = std::max(0.0, best - 2.5e-4), hi = std::min(1.0, best + 2.5e-4);
    for (int it = 0; it < 80; ++it) {
      const double m1 = lo + 0.382 * (hi - lo), m2 = lo + 0.618 * (hi - lo);
      if (seg(m1) < seg(m2)) hi = m2; else lo = m1;
    }
    const double ref_ss = std::min(bd, seg(0.5 * (lo + hi)));
    EXPECT_LE(dss, ref_ss * (1.0 + 1e-12) + 1e-15);  // ours is the exact minimum
    worst_ss = std::max(worst_ss, std::abs(dss - ref_ss) / std::max(ref_ss, 1e-12));
  }
  std::printf("[ measured ] closest points vs references: point-triangle %.1e, segment-segment %.1e (relative)\n", worst_pt, worst_ss);
  EXPECT_LT(worst_pt, 1e-12);
  EXPECT_LT(worst_ss, 1e-9);
}

TEST(MembraneContact, ForcesAreMinusTheEnergyGradient) {
  const double K = 1e9, skin = 2e-3;
  // (1) a tilted particle face under the membrane: all three kinds
  {
    Scene s = face_scene(1.2e-3);
    auto c = make(s, params(K, skin));
    const std::vector<double> x = jitter(s.X, 2e-4, 1);
    compute(c, x);
    const auto& st = c.stats();
    std::printf("[ measured ] face scene: touching node-on-membrane %zu, membrane-on-particle %zu, edge-edge %zu\n", st.touching[0], st.touching[1],
                st.touching[2]);
    EXPECT_GT(st.touching[0], 0u);
    EXPECT_GT(st.touching[1], 0u);
    EXPECT_GT(st.touching[2], 0u);
    const double e = fd_error(c, x, 1e-9);
    std::printf("[ measured ] face scene: max |f + dU/dx| / max |f| = %.1e\n", e);
    EXPECT_LT(e, 1e-6);
  }
  // (2) only edge-edge couples: a ridge under a membrane strip
  {
    Scene s = ridge_scene();
    auto c = make(s, params(K, skin));
    compute(c, s.X);
    EXPECT_EQ(c.stats().touching[0], 0u);
    EXPECT_EQ(c.stats().touching[1], 0u);
    EXPECT_GT(c.stats().touching[2], 0u);
    const double e = fd_error(c, jitter(s.X, 5e-5, 2), 1e-9);
    std::printf("[ measured ] ridge scene (edge-edge only): %.1e\n", e);
    EXPECT_LT(e, 1e-6);
  }
  // (3) nearly parallel edges (mollifier active): a particle edge 1e-2 rad off a membrane edge
  {
    Scene s;
    membrane_patch(s, 1, 1, 0.0, 0.0, 0.02, 0.02, 0.0);
    const double a = 1e-2;
    // particle tet whose top edge runs along the membrane's bottom edge y = 0, slightly rotated,
    // 1 mm below it and 5 mm beyond both ends (the end nodes are out of the skin)
    const Vec3 p0(-0.005, -0.005 * a, -0.001), p1(0.025, 0.025 * a, -0.001);
    tet(s, p0, p1, Vec3(0.01, -0.006, -0.012), Vec3(0.01, 0.004, -0.014));
    s.X = jitter(s.X, 2e-6, 3);  // off the Voronoi-region borders (the energy is C^1, not C^2, there)
    auto c = make(s, params(K, skin));
    compute(c, s.X);
    bool mollified = false;
    for (std::size_t q = 0; q < c.couples().size(); ++q) {
      const auto& cp = c.couples()[q];
      if (cp.kind != CoupleKind::EdgeEdge) continue;
      const std::int32_t* v = c.couple_nodes(q);
      const double xx = (s.node(v[1], s.X) - s.node(v[0], s.X)).cross(s.node(v[3], s.X) - s.node(v[2], s.X)).squaredNorm();
      mollified = mollified || xx < cp.eps;
    }
    EXPECT_TRUE(mollified);
    const double e = fd_error(c, s.X, 1e-9);
    std::printf("[ measured ] near-parallel edges (mollified): %.1e\n", e);
    EXPECT_LT(e, 1e-6);
  }
}

TEST(MembraneContact, ForcesAreEqualAndOppositeWithoutMoment) {
  Scene s = face_scene(1.0e-3);
  auto c = make(s, params(1e9, 2e-3, 0.5));
  std::vector<double> x = jitter(s.X, 2e-4, 5), v(x.size());
  std::mt19937_64 g(9);
  std::normal_distribution<double> nd(0.0, 0.05);
  for (double& w : v) w = nd(g);
  double worst_f = 0.0, worst_m = 0.0, fric = 0.0;
  for (int step = 0; step < 20; ++step) {
    const std::vector<double> f = compute(c, x, &v, 1e-4);
    Vec3 F = Vec3::Zero(), M = Vec3::Zero();
    double fmax = 0.0, L = 0.04;
    for (std::ptrdiff_t n = 0; n < s.n(); ++n) {
      const Vec3 fn(f[3 * n], f[3 * n + 1], f[3 * n + 2]);
      F += fn;
      M += s.node(n, x).cross(fn);
      fmax = std::max(fmax, fn.norm());
    }
    worst_f = std::max(worst_f, F.norm() / fmax);
    worst_m = std::max(worst_m, M.norm() / (fmax * L));
    for (std::size_t k = 0; k < x.size(); ++k) x[k] += 1e-4 * v[k];
    fric = c.friction_dissipation();
  }
  std::printf("[ measured ] with friction (mu 0.5): |sum f| / max|f| = %.1e, |sum x x f| / (max|f| L) = %.1e, dissipated %.3e J\n", worst_f, worst_m,
              fric);
  EXPECT_GT(fric, 0.0);
  EXPECT_LT(worst_f, 1e-13);
  EXPECT_LT(worst_m, 1e-13);
}

TEST(MembraneContact, SearchListsEveryCoupleWithinTheSkin) {
  // a cylinder membrane and 60 random tets near its wall, some pressed through it
  Scene s;
  membrane_cylinder(s, 48, 16, 0.1, 0.2);
  std::mt19937_64 g(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int k = 0; k < 60; ++k) {
    const double th = 2 * kPi * u(g), z = 0.02 + 0.16 * u(g), r = 0.1 - 0.012 + 0.01 * u(g);
    const Vec3 o(r * std::cos(th), r * std::sin(th), z);
    const Eigen::Matrix3d R = random_rotation(g);
    tet(s, o + R * Vec3(0.008, 0, 0), o + R * Vec3(-0.004, 0.007, 0), o + R * Vec3(-0.004, -0.007, 0), o + R * Vec3(0, 0, 0.009));
  }
  const double skin = 2e-3;
  for (const double ratio : {1.0, 0.2}) {  // buffer = the skin, and skin/5 (the default of fdem.physics.membrane)
    SCOPED_TRACE(ratio);
    membrane::ContactParams prm = params(1e9, skin);
    prm.buffer = ratio * skin;
    auto c = make(s, prm);
    std::vector<double> x = s.X;
    compute(c, x);
    const std::size_t searches = c.stats().searches;
    // move every node by less than buffer/2: no new search, the list must still be complete
    std::vector<double> y = x;
    std::mt19937_64 g2(4);
    std::uniform_real_distribution<double> w(-1.0, 1.0);
    for (std::size_t k = 0; k < y.size() / 3; ++k) {
      Vec3 d(w(g2), w(g2), w(g2));
      d *= 0.49 * prm.buffer / 2.0 / std::max(1e-12, d.norm());
      for (int i = 0; i < 3; ++i) y[3 * k + i] += d[i];
    }
    const std::vector<double> f_moved = compute(c, y);
    EXPECT_EQ(c.stats().searches, searches);
    // the couples skipped as provably apart (their distance at the search less twice the nodes'
    // largest move is still the skin) are none that touch: a contact searched afresh at y, which
    // skips by its own distances, gives the same doubles
    auto fresh = make(s, prm);
    const std::vector<double> f_fresh = compute(fresh, y);
    EXPECT_EQ(f_moved, f_fresh);
    EXPECT_GT(fresh.stats().touching[0] + fresh.stats().touching[1] + fresh.stats().touching[2], 50u);
    EXPECT_EQ(c.energy().stored, fresh.energy().stored);
    // brute force over all pairs of the moved state
    std::vector<std::array<std::int32_t, 3>> listed;
    for (std::size_t q = 0; q < c.couples().size(); ++q)
      listed.push_back({static_cast<std::int32_t>(c.couples()[q].kind), c.couples()[q].i, c.couples()[q].j});
    std::sort(listed.begin(), listed.end());
    auto has = [&](int kind, std::int32_t i, std::int32_t j) { return std::binary_search(listed.begin(), listed.end(), std::array<std::int32_t, 3>{kind, i, j}); };
    std::size_t within = 0, missing = 0;
    const auto& pn = c.particle_nodes();
    const auto& mn = c.membrane_nodes();
    const auto& pt = c.particle_triangles();
    const auto& pe = c.feature_edges();
    const auto& me = c.membrane_edges();
    const std::size_t nmt = s.mtri.size() / 3;
    for (std::size_t a = 0; a < pn.size(); ++a)
      for (std::size_t t = 0; t < nmt; ++t) {
        double wgt[3];
        const Vec3 p = s.node(pn[a], y);
        membrane::closest_on_triangle(p, s.node(s.mtri[3 * t], y), s.node(s.mtri[3 * t + 1], y), s.node(s.mtri[3 * t + 2], y), wgt);
        const Vec3 cp = wgt[0] * s.node(s.mtri[3 * t], y) + wgt[1] * s.node(s.mtri[3 * t + 1], y) + wgt[2] * s.node(s.mtri[3 * t + 2], y);
        if ((p - cp).norm() < skin) {
          ++within;
          missing += !has(0, static_cast<std::int32_t>(a), static_cast<std::int32_t>(t));
        }
      }
    for (std::size_t m = 0; m < mn.size(); ++m)
      for (std::size_t t = 0; 3 * t < pt.size(); ++t) {
        double wgt[3];
        const Vec3 p = s.node(mn[m], y);
        const Vec3 A = s.node(pt[3 * t], y), B = s.node(pt[3 * t + 1], y), C = s.node(pt[3 * t + 2], y);
        membrane::closest_on_triangle(p, A, B, C, wgt);
        if ((p - wgt[0] * A - wgt[1] * B - wgt[2] * C).norm() < skin) {
          ++within;
          missing += !has(1, static_cast<std::int32_t>(m), static_cast<std::int32_t>(t));
        }
      }
    for (std::size_t e = 0; 2 * e < pe.size(); ++e)
      for (std::size_t f = 0; 2 * f < me.size(); ++f) {
        double ss, tt;
        const Vec3 P = s.node(pe[2 * e], y), Q = s.node(pe[2 * e + 1], y), A = s.node(me[2 * f], y), B = s.node(me[2 * f + 1], y);
        membrane::closest_on_segments(P, Q, A, B, ss, tt);
        if ((P + ss * (Q - P) - A - tt * (B - A)).norm() < skin) {
          ++within;
          missing += !has(2, static_cast<std::int32_t>(e), static_cast<std::int32_t>(f));
        }
      }
    std::printf("[ measured ] search, buffer = %.1f skin: %zu couples within the skin (brute force), %zu listed candidates, %zu missing\n", ratio, within,
                c.couples().size(), missing);
    EXPECT_GT(within, 50u);
    EXPECT_EQ(missing, 0u);
    // one more move beyond buffer/2 triggers a search
    for (double& v : y) v += 0.6 * skin;
    compute(c, y);
    EXPECT_EQ(c.stats().searches, searches + 1);
  }
}

TEST(MembraneContact, CoulombFrictionSlidesAtMuNAndDissipatesMuNTimesTheSlip) {
  // a tet apex under the centroid of a membrane triangle, pressed into the skin, sliding along x
  Scene s;
  membrane_patch(s, 2, 2, 0.0, 0.0, 0.04, 0.04, 0.0);
  const double skin = 2e-3, K = 1e9, mu = 0.4, gap = 1.5e-3;
  const Vec3 apex(0.04 / 3.0, 0.02 / 3.0, -gap);  // the centroid of triangle (0, 0)-(0.02, 0)-(0.02, 0.02)
  tet(s, apex, apex + Vec3(-0.006, -0.005, -0.012), apex + Vec3(0.007, -0.004, -0.012), apex + Vec3(0.0, 0.007, -0.012));
  auto c = make(s, params(K, skin, mu));
  const std::int32_t a = static_cast<std::int32_t>(s.n() - 4);  // the apex node
  std::vector<double> x = s.X, v(x.size(), 0.0);
  const double dt = 1e-5, vel = 0.2;  // 2 um per step; the spring saturates after mu N / k_t = 0.2 mm
  for (std::size_t k = a; k < static_cast<std::size_t>(s.n()); ++k) v[3 * k] = vel;
  double N = 0.0, Ft = 0.0, D0 = 0.0;
  const int steps = 400;
  std::vector<double> f;
  for (int n = 0; n < steps; ++n) {
    f = compute(c, x, &v, dt);
    if (n == 200) D0 = c.friction_dissipation();
    for (std::size_t k = a; k < static_cast<std::size_t>(s.n()); ++k) x[3 * k] += dt * vel;
  }
  EXPECT_EQ(c.touching(), 1u);
  N = -f[3 * a + 2];  // the membrane above pushes the apex down
  Ft = f[3 * a];
  const double A = c.node_area()[static_cast<std::size_t>(a)];
  const double D = c.friction_dissipation() - D0;
  std::printf("[ measured ] friction: N = %.4f N (K A (d^-d) = %.4f N), F_t/(mu N) = %.12f, dissipation / (mu N slip) = %.12f\n", N, K * A * (skin - gap),
              -Ft / (mu * N), D / (mu * N * 199 * dt * vel));
  EXPECT_NEAR(N, K * A * (skin - gap), 1e-9 * N);
  EXPECT_NEAR(-Ft, mu * N, 1e-9 * N);
  EXPECT_NEAR(D, mu * N * 199 * dt * vel, 1e-6 * D);
}

// A 96 x 24 membrane cylinder (R = 0.1 m, H = 0.2 m) with n randomly turned tets just inside its
// wall, and random node velocities v (0.1 m/s rms); seed fixes both.
Scene tets_at_the_wall(unsigned seed, int n, std::vector<double>& v) {
  Scene s;
  membrane_cylinder(s, 96, 24, 0.1, 0.2);
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int k = 0; k < n; ++k) {
    const double th = 2 * kPi * u(g), z = 0.02 + 0.16 * u(g), r = 0.1 - 0.011 + 0.004 * u(g);
    const Vec3 o(r * std::cos(th), r * std::sin(th), z);
    const Eigen::Matrix3d R = random_rotation(g);
    tet(s, o + R * Vec3(0.008, 0, 0), o + R * Vec3(-0.004, 0.007, 0), o + R * Vec3(-0.004, -0.007, 0), o + R * Vec3(0, 0, 0.009));
  }
  v.assign(s.X.size(), 0.0);
  std::normal_distribution<double> nd(0.0, 0.1);
  for (double& w : v) w = nd(g);
  return s;
}

TEST(MembraneContact, BitwiseIdenticalForAnyThreadCount) {
  std::vector<double> v;
  const Scene s = tets_at_the_wall(8, 400, v);
  std::vector<double> f[2], E[2];
  const int threads[2] = {1, 2};
  std::size_t couples = 0, touching = 0;
  for (int r = 0; r < 2; ++r) {
    omp_set_num_threads(threads[r]);
    auto c = make(s, params(1e9, 2e-3, 0.5));
    std::vector<double> x = s.X;
    for (int step = 0; step < 5; ++step) {
      f[r] = compute(c, x, &v, 1e-4);
      for (std::size_t k = 0; k < x.size(); ++k) x[k] += 1e-4 * v[k];
    }
    const auto e = c.energy();
    E[r] = {e.stored, e.friction, c.penalty_energy(), c.stats().min_distance};
    couples = c.couples().size();
    touching = c.touching();
  }
  omp_set_num_threads(2);
  std::printf("[ measured ] threads: %zu candidate couples, %zu touching\n", couples, touching);
  EXPECT_GT(couples, 1000u);
  EXPECT_GT(touching, 100u);
  EXPECT_TRUE(f[0] == f[1]);
  EXPECT_TRUE(E[0] == E[1]);
}

// The per-couple distance bounds are part of a checkpoint: a restored contact skips the couples
// that the uninterrupted one skips (without them it computed every couple until its next search:
// the same forces; the demo triaxial on 2 ranks went 35.6 steps/s so, 40.2 with its lists fresh) and
// gives the same forces.
TEST(MembraneContact, ARestoredContactSkipsTheCouplesTheUninterruptedOneSkips) {
  std::vector<double> v;
  const Scene s = tets_at_the_wall(9, 300, v);
  const double dt = 1e-4;
  auto a = make(s, params(1e9, 2e-3, 0.5));
  std::vector<double> x = s.X;
  for (int step = 0; step < 3; ++step) {
    compute(a, x, &v, dt);
    for (std::size_t k = 0; k < x.size(); ++k) x[k] += dt * v[k];
  }
  core::Archive saved;
  a.save(saved);
  auto b = make(s, params(1e9, 2e-3, 0.5));
  core::Archive in(saved.bytes);
  b.load(in);
  const std::size_t a0 = a.stats().evaluated, b0 = b.stats().evaluated, searches = a.stats().searches;
  std::vector<double> fa, fb, xb = x;
  for (int step = 0; step < 4; ++step) {
    fa = compute(a, x, &v, dt);
    fb = compute(b, xb, &v, dt);
    for (std::size_t k = 0; k < x.size(); ++k) x[k] += dt * v[k];
    xb = x;
  }
  const std::size_t ea = a.stats().evaluated - a0, eb = b.stats().evaluated - b0;
  std::printf("[ measured ] 4 steps: %zu of %zu couple evaluations (uninterrupted), %zu (restored)\n", ea, 4 * a.couples().size(), eb);
  EXPECT_EQ(a.stats().searches, searches);  // no search in between: the bounds of the saved one decide
  EXPECT_LT(ea, 4 * a.couples().size() / 2);  // most couples are bounded apart
  EXPECT_EQ(eb, ea);
  EXPECT_TRUE(fa == fb);
  EXPECT_GT(b.touching(), 50u);
}

TEST(MembraneContact, SurfaceChangeIsBookedAsWork) {
  Scene s = face_scene(1.0e-3);
  auto c = make(s, params(1e9, 2e-3));
  compute(c, s.X);
  const double U0 = c.penalty_energy();
  // add a second tet, already inside the skin, to the particle surface (a "fracture face")
  const std::size_t np = s.ptri.size();
  tet(s, Vec3(0.031, 0.031, -0.0015), Vec3(0.037, 0.031, -0.0015), Vec3(0.034, 0.037, -0.0015), Vec3(0.034, 0.033, -0.01));
  ASSERT_GT(s.ptri.size(), np);
  membrane::ParticleContact c2;
  c2.setup(s.mtri.data(), static_cast<std::ptrdiff_t>(s.mtri.size() / 3), s.X.data(), s.n(), params(1e9, 2e-3));
  c2.set_particle_surface(s.ptri.data(), static_cast<std::ptrdiff_t>(np / 3));
  compute(c2, s.X);
  EXPECT_DOUBLE_EQ(c2.penalty_energy(), U0);
  EXPECT_EQ(c2.surface_work(), 0.0);
  c2.set_particle_surface(s.ptri.data(), static_cast<std::ptrdiff_t>(s.ptri.size() / 3));
  compute(c2, s.X);
  std::printf("[ measured ] surface change: U %.4e -> %.4e J, booked %.4e J\n", U0, c2.penalty_energy(), c2.surface_work());
  EXPECT_GT(c2.penalty_energy(), U0);
  EXPECT_NEAR(c2.surface_work(), c2.penalty_energy() - U0, 1e-15);
  EXPECT_DOUBLE_EQ(c2.energy().work, c2.surface_work());
}

TEST(MembraneContact, FeatureEdgesOfAFlatFacetAndOfATriangleSoup) {
  // a square facet split into 4 triangles around a centre node (+ a ridge): inner edges are not
  // features; the same facet as a soup (own nodes per triangle) gives the same classification
  for (int soup = 0; soup < 2; ++soup) {
    Scene s;
    membrane_patch(s, 1, 1, 0.0, 0.0, 0.01, 0.01, 0.1);
    const Vec3 P[5] = {Vec3(0, 0, 0), Vec3(0.01, 0, 0), Vec3(0.01, 0.01, 0), Vec3(0, 0.01, 0), Vec3(0.005, 0.005, 0)};
    const int T[4][3] = {{0, 1, 4}, {1, 2, 4}, {2, 3, 4}, {3, 0, 4}};
    std::int32_t id[5];
    if (!soup)
      for (int k = 0; k < 5; ++k) id[k] = s.add(P[k]);
    for (const auto& t : T) {
      std::int32_t v[3];
      for (int k = 0; k < 3; ++k) v[k] = soup ? s.add(P[t[k]]) : id[t[k]];
      s.ptri.insert(s.ptri.end(), {v[0], v[1], v[2]});
    }
    auto c = make(s, params(1e9, 2e-3));
    compute(c, s.X);
    // the open facet's 4 boundary edges are features (one triangle each), the 4 inner ones not
    EXPECT_EQ(c.feature_edges().size() / 2, 4u) << (soup ? "soup" : "connected");
  }
}

// The largest eigenvalue of M^-1/2 K M^-1/2, K = -df/dx by central differences (mu = 0).
double true_omega2(membrane::ParticleContact& c, const std::vector<double>& x, const std::vector<double>& mass) {
  const std::size_t nd = x.size();
  const double h = 1e-9;
  Eigen::MatrixXd Kh(nd, nd);
  for (std::size_t d = 0; d < nd; ++d) {
    std::vector<double> xp = x, xm = x;
    xp[d] += h;
    xm[d] -= h;
    const std::vector<double> fp = compute(c, xp), fm = compute(c, xm);
    for (std::size_t i = 0; i < nd; ++i) Kh(i, d) = -(fp[i] - fm[i]) / (2 * h);
  }
  Kh = 0.5 * (Kh + Kh.transpose());
  Eigen::VectorXd mi(nd);
  for (std::size_t i = 0; i < nd; ++i) mi[i] = 1.0 / std::sqrt(mass[i / 3]);
  const Eigen::MatrixXd A = mi.asDiagonal() * Kh * mi.asDiagonal();
  return Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(A).eigenvalues().maxCoeff();
}

TEST(MembraneContact, TimeStepBoundCoversTheContactFrequency) {
  // (1) face to face: the tet's top face pressed flat into the membrane; (2) vertex to vertex:
  // the tet's apex right under a membrane node (every duplicate at full weight)
  const double K = 1e9, skin = 2e-3, rho_m = 930.0, t0 = 2e-3;
  for (int config = 0; config < 2; ++config) {
    Scene s;
    if (config == 0) s = face_scene(0.8e-3);
    else {
      membrane_patch(s, 4, 4, 0.0, 0.0, 0.04, 0.04, 0.0);
      const Vec3 a(0.02, 0.02, -0.8e-3);
      tet(s, a, a + Vec3(-0.006, -0.005, -0.012), a + Vec3(0.007, -0.004, -0.012), a + Vec3(0.0, 0.007, -0.012));
    }
    auto c = make(s, params(K, skin));
    compute(c, s.X);
    const std::size_t nm = 25;
    std::vector<double> mass(s.X.size() / 3, 0.0);
    for (std::size_t k = 0; k < mass.size(); ++k) mass[k] = k < nm ? rho_m * t0 * c.node_area()[k] : 2700.0 * 1e-6 / 4.0;
    const double w2 = true_omega2(c, s.X, mass), bound = c.omega2_bound(mass.data());
    std::printf("[ measured ] time step, %s: true omega^2 %.3e, bound %.3e (ratio %.2f); 2 K / (rho t0) = %.3e\n", config ? "vertex on node" : "face to face", w2,
                bound, bound / w2, 2 * K / (rho_m * t0));
    EXPECT_GT(bound, w2);
  }
}

TEST(MembraneContact, FrictionOnAFoldedTriangleDissipatesWhatItsForcesDo) {
  // A membrane triangle folded nearly flat onto a line (a slack membrane does that), a tet apex
  // pressed into its skin, every node at its own constant velocity: the booked dissipation plus
  // the spring energy equals the work the friction forces took from the nodes, -sum f.v dt
  // summed over the steps (f = forces with friction less those without), to the scheme's
  // first-order term, and it stays below mu N times the largest possible slip. The moment
  // compensation over the triangle's nearly collinear nodes has an ill-conditioned J; with its
  // plain inverse a spurious spin about the line made the friction take 1.2e-2 J here (5x
  // that bound, 300x what it takes now).
  Scene s;
  const std::int32_t m0 = s.add(Vec3(0.0, 0.0, 0.0)), m1 = s.add(Vec3(0.02, 0.0, 0.0)), m2 = s.add(Vec3(0.01, 2e-6, 0.0));
  s.mtri = {m0, m1, m2};
  const double skin = 2e-3, K = 1e9, mu = 0.5;
  const Vec3 apex(0.01, 1e-6, -1.2e-3);
  tet(s, apex, apex + Vec3(-0.006, -0.005, -0.012), apex + Vec3(0.007, -0.004, -0.012), apex + Vec3(0.0, 0.007, -0.012));
  auto with = make(s, params(K, skin, mu)), without = make(s, params(K, skin, 0.0));
  std::vector<double> x = s.X, v(x.size(), 0.0);
  std::mt19937_64 g(4);
  std::normal_distribution<double> nd(0.0, 0.05);
  for (double& w : v) w = nd(g);
  double vmax = 0.0;
  for (std::size_t k = 0; k < v.size(); k += 3) vmax = std::max(vmax, Vec3(v[k], v[k + 1], v[k + 2]).norm());
  const double dt = 1e-6;
  double work = 0.0, bound = 0.0;
  for (int step = 0; step < 200; ++step) {
    const std::vector<double> f = compute(with, x, &v, dt), f0 = compute(without, x, &v, dt);
    double normal = 0.0;  // the normal force on the particle's nodes
    for (std::ptrdiff_t n = 3; n < s.n(); ++n) normal += Vec3(f0[3 * n], f0[3 * n + 1], f0[3 * n + 2]).norm();
    bound += mu * normal * 2.5 * vmax * dt;  // mu N times a relative slip of at most 2.5 max |v| dt
    for (std::size_t k = 0; k < x.size(); ++k) work -= (f[k] - f0[k]) * v[k] * dt;
    for (std::size_t k = 0; k < x.size(); ++k) x[k] += dt * v[k];
  }
  const double booked = with.friction_dissipation() + with.spring_energy();
  std::printf("[ measured ] folded triangle (J eigenvalue ratio ~1e-8): booked friction energy %.4e J, work of the friction forces %.4e J, "
              "at most mu N x slip %.4e J; %zu couples touching\n", booked, work, bound, with.touching());
  EXPECT_GT(with.touching(), 0u);
  EXPECT_GT(work, 0.0);
  EXPECT_LT(work, bound);
  EXPECT_NEAR(booked, work, 1e-2 * work);  // the return map's first-order term in the stick phase
}
