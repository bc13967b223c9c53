// Tests of the cohesive interface elements, cpp_kernels/include/fdem/cohesive/elements.hpp
// (paper Sect. 2.3): integration weights, frame and objectivity, single-CIE traction-separation
// and energy to failure in modes I, II and mixed (Eq. 9-10), the onset envelope (Eq. 6, 8),
// unload/reload, compression and residual friction (Eq. 7), the removal rule, thread
// determinism, the blocked fast kernel against the one-CIE-at-a-time reference (same doubles),
// input checks, the time-step bound, and a two-tet run through solver::ExplicitSolver.
// Lines starting with "[ measured ]" print the numbers quoted in docs/cohesive-elements.md.
#include <gtest/gtest.h>

#include <memory>
#include <omp.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "fdem/cohesive/elements.hpp"
#include "fdem/solver/explicit_dynamics.hpp"
#include "fdem/cohesive/strength_sampling.hpp"
#include "test_material.hpp"

using namespace fdem;
using Eigen::Vector3d;
namespace coh = fdem::cohesive;

namespace {

const double kPi = 3.14159265358979323846;
using fdem_test::deg;

// The law tests' material (cohesive_test_material.hpp).
coh::Params material(double beta = 1.0) { return fdem_test::cohesive_material(beta); }

Eigen::Matrix3d rotation() {
  return Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()).toRotationMatrix();
}

// One CIE between two coincident facets: nodes 0..nfn-1 are side A, nfn..2nfn-1 side B.
// The facet is a rotated and shifted triangle; P2 edge nodes at the edge midpoints, optionally
// pushed out of plane by `bulge` (a curved facet).
struct OneCIE {
  int nfn;
  std::vector<double> X;
  cohesive::Elements e;
  Vector3d n, s1, s2;  // the reference frame of the facet
  double A = 0.0;
  OneCIE(int nfn_, const coh::Params& p, double bulge = 0.0) : nfn(nfn_) {
    const Eigen::Matrix3d R = rotation();
    const Vector3d shift(0.1, -0.2, 0.3);
    std::vector<Vector3d> v = {{0, 0, 0}, {0.012, 0.001, 0}, {0.003, 0.009, 0}};
    if (nfn == 6) {
      v.push_back(0.5 * (v[0] + v[1]) + Vector3d(0, 0, bulge));
      v.push_back(0.5 * (v[1] + v[2]) + Vector3d(0, 0, bulge));
      v.push_back(0.5 * (v[2] + v[0]) + Vector3d(0, 0, bulge));
    }
    for (int side = 0; side < 2; ++side)
      for (const auto& q : v) {
        const Vector3d y = R * q + shift;
        X.insert(X.end(), y.data(), y.data() + 3);
      }
    n = R * Vector3d(0, 0, 1);
    s1 = (R * (v[1] - v[0])).normalized();
    s2 = n.cross(s1);
    A = 0.5 * (v[1] - v[0]).cross(v[2] - v[0]).norm();
    std::vector<std::int32_t> nodes(2 * nfn);
    for (int k = 0; k < 2 * nfn; ++k) nodes[k] = k;
    e.setup(nodes.data(), 1, nfn, X.data(), 2 * nfn);
    set(p);
  }
  void set(const coh::Params& p) { e.set_material(p, &p.ft, &p.c, &p.GIc, &p.GIIc); }
  // Positions with side B translated by the local separation d = (dn, ds1, ds2).
  std::vector<double> positions(const Vector3d& d) const {
    std::vector<double> x = X;
    const Vector3d g = d[0] * n + d[1] * s1 + d[2] * s2;
    for (int k = nfn; k < 2 * nfn; ++k)
      for (int i = 0; i < 3; ++i) x[3 * k + i] += g[i];
    return x;
  }
  // Total internal force on side B [N] and on side A.
  Vector3d force(int side) const {
    Vector3d f = Vector3d::Zero();
    for (int k = 0; k < nfn; ++k) {
      Vector3d fk;
      e.slot_force(0, side, k, fk.data());
      f += fk;
    }
    return f;
  }
  Vector3d local_traction() const {  // nominal traction (force on B per reference area), local
    const Vector3d F = force(1) / e.area[0];
    return Vector3d(F.dot(n), F.dot(s1), F.dot(s2));
  }
};

// Independent Eq. (6) and (9)-(10).
double fs_ref(const coh::Params& p, double tn) { return tn < p.ft ? p.c - tn * p.tan_phi_i : p.c - p.ft * p.tan_phi_i; }
double gc_power_law(const coh::Params& p, const Vector3d& e) {
  const double en = std::max(e[0], 0.0);
  const double wI = p.kn * en * en, wII = p.ks * (e[1] * e[1] + e[2] * e[2]);
  const double B = wII / (wI + wII);
  return 1.0 / std::pow(std::pow((1.0 - B) / p.GIc, p.beta) + std::pow(B / p.GIIc, p.beta), 1.0 / p.beta);
}

struct Failure {
  double Ed, W, peak, curve_err;
  bool broken;
};

// Proportional, displacement-controlled separation along the local unit direction e, n_inc
// increments to 1.02 delta_f; compares every traction with the bilinear law.
Failure drive_to_failure(OneCIE& c, const coh::Params& p, const Vector3d& e, int n_inc) {
  // onset on the ray by bisection on Eq. (8) with undamaged tractions
  auto idx = [&](double l) {
    const double tn = p.kn * l * e[0], ts = p.ks * l * std::hypot(e[1], e[2]);
    const double a = std::max(tn, 0.0) / p.ft, b = ts / fs_ref(p, tn);
    return a * a + b * b;
  };
  double lo = 0, hi = 1e-9;
  while (idx(hi) < 1) hi *= 2;
  for (int i = 0; i < 200; ++i) ((idx(0.5 * (lo + hi)) < 1) ? lo : hi) = 0.5 * (lo + hi);
  const double l0 = 0.5 * (lo + hi);
  const double en = std::max(e[0], 0.0), es2 = e[1] * e[1] + e[2] * e[2];
  const double dm_e = std::sqrt(en * en + es2), kdir = (p.kn * en * en + p.ks * es2) / (dm_e * dm_e);
  const double GC = gc_power_law(p, e);
  const double d0 = l0 * dm_e, df = 2 * GC / (kdir * d0), lf = df / dm_e;
  Failure out{0, 0, 0, 0, false};
  Vector3d F_prev = Vector3d::Zero(), xb_prev = Vector3d::Zero();
  for (int k = 1; k <= n_inc; ++k) {
    const double l = 1.02 * lf * k / n_inc;
    const Vector3d d = l * e;
    const std::vector<double> x = c.positions(d);
    c.e.update(x.data(), 0.0);
    const Vector3d F = c.force(1);
    const Vector3d xb = d[0] * c.n + d[1] * c.s1 + d[2] * c.s2;  // rigid translation of side B
    out.W += 0.5 * (F + F_prev).dot(xb - xb_prev);
    F_prev = F;
    xb_prev = xb;
    const Vector3d t = c.local_traction();
    const double dm = l * dm_e;
    const double D = dm <= d0 ? 0.0 : (dm >= df ? 1.0 : df * (dm - d0) / (dm * (df - d0)));
    const Vector3d t_ref = (1 - D) * Vector3d(p.kn * d[0], p.ks * d[1], p.ks * d[2]);
    out.curve_err = std::max(out.curve_err, (t - t_ref).norm() / p.ft);
    out.peak = std::max(out.peak, std::hypot(std::max(t[0], 0.0), std::hypot(t[1], t[2])));
    // equal and opposite forces
    EXPECT_LE((c.force(0) + c.force(1)).norm(), 1e-12 * (c.force(1).norm() + 1e-30));
  }
  out.Ed = c.e.fracture_dissipation();
  out.broken = c.e.broken[0] != 0;
  EXPECT_NEAR(out.Ed / (GC * c.A), 1.0, 1e-10) << "dissipation to failure = G_C x area";
  return out;
}

}  // namespace

TEST(CohesiveElementWeights, P1AndP2StraightFacetsIntegrateConstantsAndLinearsExactly) {
  for (int nfn : {3, 6}) {
    OneCIE c(nfn, material());
    const double* w = &c.e.weight[0];
    double sum = 0;
    Vector3d first = Vector3d::Zero(), centroid = Vector3d::Zero();
    for (int k = 0; k < nfn; ++k) {
      sum += w[k];
      first += w[k] * Eigen::Map<const Vector3d>(&c.X[3 * k]);
    }
    for (int k = 0; k < 3; ++k) centroid += Eigen::Map<const Vector3d>(&c.X[3 * k]) / 3.0;
    EXPECT_NEAR(sum / c.A, 1.0, 1e-14);
    EXPECT_NEAR(c.e.area[0] / c.A, 1.0, 1e-14);
    EXPECT_LE((first / sum - centroid).norm(), 1e-14);  // linear fields: exact first moment
    for (int k = 0; k < nfn; ++k) {
      const double expect = nfn == 3 ? 1.0 / 3.0 : (k < 3 ? 1.0 / 12.0 : 1.0 / 4.0);
      EXPECT_NEAR(w[k] / c.A, expect, 1e-14) << "nfn " << nfn << " point " << k;
    }
  }
}

TEST(CohesiveElementWeights, CurvedP2FacetAreaMatchesAFineQuadrature) {
  OneCIE c(6, material(), 0.002);  // edge midpoints lifted 2 mm out of a ~10 mm facet
  // reference: area of the quadratic map by a fine midpoint rule on a 400 x 400 grid
  const double* XA[6];
  for (int k = 0; k < 6; ++k) XA[k] = &c.X[3 * k];
  const int m = 400;
  double ref = 0.0;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m - i; ++j) {
      // lower-left cell triangle centroid and (if present) the upper one
      const double h = 1.0 / m;
      ref += 0.5 * h * h * cohesive::facet::area_element(6, XA, (i + 1.0 / 3) * h, (j + 1.0 / 3) * h);
      if (i + j < m - 1) ref += 0.5 * h * h * cohesive::facet::area_element(6, XA, (i + 2.0 / 3) * h, (j + 2.0 / 3) * h);
    }
  std::printf("[ measured ] curved P2 facet: lumped area / exact area - 1 = %.2e (flat area ratio %.4f)\n", c.e.area[0] / ref - 1, c.A / ref);
  EXPECT_NEAR(c.e.area[0] / ref, 1.0, 2e-3);
  EXPECT_GT(ref / c.A, 1.01);  // the bulge does change the area: the check can fail
}

TEST(CohesiveElement, PureModeIAndIIAndMixedModeDissipateGcTimesArea) {
  for (int nfn : {3, 6})
    for (double beta : {1.0, 2.0}) {
      const coh::Params p = material(beta);
      for (double angle : {0.0, 30.0, 45.0, 60.0, 90.0}) {
        OneCIE c(nfn, p);
        // opening at `angle` from the normal; the shear part split between s1 and s2
        const double a = deg(angle);
        const Vector3d e(std::cos(a), std::sin(a) * std::cos(0.4), std::sin(a) * std::sin(0.4));
        const Failure f = drive_to_failure(c, p, e, 400);
        const double GC = gc_power_law(p, e);
        std::printf("[ measured ] P%d beta %.0f angle %2.0f: G_C %.2f J/m^2, E_d/(G_C A) - 1 = %.1e, W/(G_C A) - 1 = %.1e, curve err %.1e f_t\n",
                    nfn == 3 ? 1 : 2, beta, angle, GC, f.Ed / (GC * c.A) - 1, f.W / (GC * c.A) - 1, f.curve_err);
        EXPECT_NEAR(f.W / (GC * c.A), 1.0, 0.01) << "work to failure within 1 %";
        EXPECT_LT(f.curve_err, 1e-9) << "tractions on the bilinear law";
        EXPECT_TRUE(f.broken) << "removed after full failure in opening";
        EXPECT_EQ(c.e.free_face[0], 1);
        EXPECT_EQ(c.e.free_face[1], 1);
        EXPECT_EQ(c.force(1).norm(), 0.0);
        EXPECT_EQ(c.e.stored_energy(), 0.0);
        if (angle == 0.0) {
          EXPECT_NEAR(f.peak / p.ft, 1.0, 1e-3) << "mode I peak = f_t";
        }
        if (angle == 90.0) {
          EXPECT_NEAR(f.peak / p.c, 1.0, 1e-3) << "mode II peak = c";
        }
      }
    }
}

TEST(CohesiveElement, RigidMotionOfBothSidesLeavesTheLocalTractionUnchanged) {
  for (int nfn : {3, 6}) {
    const coh::Params p = material();
    OneCIE c(nfn, p);
    const Vector3d d(0.3e-6, 0.2e-6, -0.1e-6);  // elastic
    std::vector<double> x = c.positions(d);
    c.e.update(x.data(), 0.0);
    const Vector3d t0 = c.local_traction();
    // rotate everything by 90 degrees about an arbitrary axis and shift
    const Eigen::Matrix3d Q = Eigen::AngleAxisd(kPi / 2, Vector3d(-1, 0.5, 2).normalized()).toRotationMatrix();
    for (int k = 0; k < 2 * nfn; ++k) {
      Eigen::Map<Vector3d> y(&x[3 * k]);
      y = Q * y + Vector3d(1, 2, 3);
    }
    OneCIE c2(nfn, p);
    c2.e.update(x.data(), 0.0);
    const Vector3d F = c2.force(1) / c2.e.area[0];
    const Vector3d t1(F.dot(Q * c.n), F.dot(Q * c.s1), F.dot(Q * c.s2));
    EXPECT_LE((t1 - t0).norm(), 1e-9 * t0.norm()) << "nfn " << nfn;
    EXPECT_NEAR(t0[0], p.kn * d[0], 1e-9 * p.kn * d[0]);
    EXPECT_NEAR(t0[1], p.ks * d[1], 1e-9 * std::abs(p.ks * d[1]));
    EXPECT_NEAR(c.e.stored_energy(), c.A * 0.5 * (p.kn * d[0] * d[0] + p.ks * (d[1] * d[1] + d[2] * d[2])), 1e-9 * c.e.stored_energy());
  }
}

TEST(CohesiveElement, OnsetEnvelopeFollowsEq6AndEq8) {
  // Hold a normal separation, grow the shear along s1; the shear traction at onset must be
  // f_s(t_n) sqrt(1 - (<t_n>/f_t)^2).
  const coh::Params p = material();
  double worst = 0.0;
  for (double tn : {-30e6, -15e6, -5e6, 0.0, 4e6, 8e6, 10.5e6}) {
    OneCIE c(3, p);
    const double dn = tn / p.kn;
    const double expect = fs_ref(p, tn) * std::sqrt(1.0 - std::pow(std::max(tn, 0.0) / p.ft, 2));
    const double ds_end = 1.5 * expect / p.ks;
    double t_onset = -1;
    const int n = 10000;
    for (int k = 0; k <= n && t_onset < 0; ++k) {
      const std::vector<double> x = c.positions(Vector3d(dn, ds_end * k / n, 0.0));
      c.e.update(x.data(), 0.0);
      if (c.e.state[0].initiated) t_onset = c.e.state[0].t0_shear;
    }
    ASSERT_GT(t_onset, 0) << "tn = " << tn;
    EXPECT_NEAR(c.e.state[0].t0_n / p.kn, dn, 1e-3 * std::abs(dn) + 1e-9 * ds_end) << "t_n at onset is the held one";
    worst = std::max(worst, std::abs(t_onset / expect - 1));
  }
  std::printf("[ measured ] element onset envelope, t_n = -30..10.5 MPa: max |t_shear/t_Eq6,8 - 1| = %.1e\n", worst);
  EXPECT_LT(worst, 1e-3);
}

TEST(CohesiveElement, UnloadReloadFollowsTheDamagedStiffnessAndDamageDoesNotHeal) {
  const coh::Params p = material();
  OneCIE c(3, p);
  const double d0 = p.ft / p.kn, df = 2 * p.GIc / p.ft;
  const double dmid = d0 + 0.5 * (df - d0);
  for (int k = 1; k <= 200; ++k) {
    const auto x = c.positions(Vector3d(dmid * k / 200, 0, 0));
    c.e.update(x.data(), 0.0);
  }
  const double D = c.e.state[0].D;
  EXPECT_NEAR(D, df * (dmid - d0) / (dmid * (df - d0)), 1e-12);
  // unload to 40 % and into compression, then reload: t = (1 - D) kn dn in opening, kn dn closed
  for (double f : {0.4, 0.0, -0.05, 0.3, 0.8, 1.0}) {
    const auto x = c.positions(Vector3d(f * dmid, 0, 0));
    c.e.update(x.data(), 0.0);
    const double tn = c.local_traction()[0];
    const double expect = f >= 0 ? (1 - D) * p.kn * f * dmid : p.kn * f * dmid;
    EXPECT_NEAR(tn, expect, 1e-9 * p.ft) << "f = " << f;
    EXPECT_EQ(c.e.state[0].D, D) << "damage does not change below delta_max";
  }
  EXPECT_FALSE(c.e.broken[0]);
}

TEST(CohesiveElement, CompressionDoesNotDamageAndFailedFacesUnderCompressionCarryFriction) {
  const coh::Params p = material();
  OneCIE c(6, p);
  // strong compression alone: penalty response, no initiation
  const double dn = -100e6 / p.kn;
  for (int k = 1; k <= 50; ++k) {
    const auto x = c.positions(Vector3d(dn * k / 50, 0, 0));
    c.e.update(x.data(), 0.0);
  }
  EXPECT_NEAR(c.local_traction()[0], p.kn * dn, 1e-9 * std::abs(p.kn * dn));
  for (int k = 0; k < 6; ++k) EXPECT_FALSE(c.e.state[k].initiated);
  EXPECT_EQ(c.e.fracture_dissipation(), 0.0);
  // at t_n = -20 MPa: shear into softening; the damaged part slides on the residual friction
  // of Eq. 7, t_s = (1 - D) k_s delta_s + D tan(phi_f) |t_n|
  OneCIE s(6, p);
  const double dn2 = -20e6 / p.kn;
  const double ds_fail = 2 * 2 * p.GIIc / (p.c + 20e6 * p.tan_phi_i);  // past delta_f
  const int n = 2000;
  for (int k = 1; k <= n; ++k) {
    const auto x = s.positions(Vector3d(dn2, 0.4 * ds_fail * k / n, 0));
    s.e.update(x.data(), 0.0);
  }
  const double D = s.e.state[0].D;
  ASSERT_GT(D, 0.3);
  ASSERT_LT(D, 0.99);
  const Vector3d t = s.local_traction();
  const double friction = -t[0] * p.tan_phi_f;
  const double expect = (1 - D) * p.ks * 0.4 * ds_fail + D * friction;
  std::printf("[ measured ] element softening at t_n = -20 MPa, D = %.3f: t_s / ((1-D) k_s d_s + D tan(phi_f)|t_n|) - 1 = %.1e\n",
              D, t[1] / expect - 1);
  EXPECT_NEAR(t[0], -20e6, 1e-6 * 20e6) << "compression is never damaged";
  EXPECT_NEAR(t[1] / expect, 1.0, 1e-9) << "residual friction, Eq. 7, on the damaged part";
  EXPECT_GT(s.e.friction_dissipation(), 0.0);
  EXPECT_FALSE(s.e.broken[0]);
  // shear on to D = 1: removed although closed (the contact takes over); the energy still
  // stored (compressive penalty) is booked into E_d, nothing is left in the CIE
  double stored = 0.0, Ed_before = 0.0;
  for (int k = 1; k <= n && !s.e.broken[0]; ++k) {
    stored = s.e.stored_energy();
    Ed_before = s.e.fracture_dissipation();
    const auto x = s.positions(Vector3d(dn2, (0.4 + 0.6 * k / n) * ds_fail, 0));
    s.e.update(x.data(), 0.0);
  }
  EXPECT_TRUE(s.e.broken[0]) << "failed under compression: removed";
  EXPECT_EQ(s.e.free_face[0] + s.e.free_face[1], 2);
  EXPECT_EQ(s.e.stored_energy(), 0.0);
  const double compression = 0.5 * p.kn * dn2 * dn2 * s.A;
  EXPECT_GT(s.e.fracture_dissipation() - Ed_before, 0.99 * compression) << "the compressive energy at removal goes to E_d";
  EXPECT_LT(s.e.fracture_dissipation() - Ed_before, 2.0 * stored) << "the last step adds the stored energy and its own small release";
  for (int k = 0; k < 3 * s.nfn; ++k) EXPECT_EQ(s.e.point_force[k], 0.0);
}

TEST(CohesiveElement, SoftenedOnceThePointDamageReachesTheThreshold) {
  // Mode I: D = delta_f (delta - delta_0) / (delta (delta_f - delta_0)) reaches the threshold Ds
  // at delta = delta_f delta_0 / (delta_f - Ds (delta_f - delta_0)); the flag tells the contact
  // that the CIE no longer holds its neighbours together.
  const coh::Params p = material();
  const double Ds = cohesive::Elements::kSoftened;
  const double d0 = p.ft / p.kn, df = 2 * p.GIc / p.ft, dh = df * d0 / (df - Ds * (df - d0));
  for (int nfn : {3, 6}) {
    OneCIE c(nfn, p);
    for (int k = 1; k <= 100; ++k) {
      const auto x = c.positions(Vector3d(0.98 * dh * k / 100, 0, 0));
      c.e.update(x.data(), 0.0);
    }
    EXPECT_EQ(c.e.softened[0], 0) << "D = " << c.e.state[0].D;
    EXPECT_LT(c.e.state[0].D, Ds);
    for (int k = 1; k <= 10; ++k) {
      const auto x = c.positions(Vector3d((0.98 + 0.04 * k / 10) * dh, 0, 0));
      c.e.update(x.data(), 0.0);
    }
    EXPECT_EQ(c.e.softened[0], 1) << "D = " << c.e.state[0].D;
    EXPECT_FALSE(c.e.broken[0]);
  }
}

TEST(CohesiveElement, AHingeIsSoftenedByItsMostDamagedPoint) {
  // Side B turned about node 0 (P1: its points are at the nodes): node 0 stays closed, nodes 1
  // and 2 open by 1.5 x the separation where D = 0.9. The mean damage stays below 0.9 (node 0 is
  // virgin), but the faces hinge about node 0: softened, so that the contact stops taking the
  // cells around its vertices as held together (contact/topology.hpp rule 3).
  const coh::Params p = material();
  const double Ds = cohesive::Elements::kSoftened;
  const double d0 = p.ft / p.kn, df = 2 * p.GIc / p.ft, dh = df * d0 / (df - Ds * (df - d0));
  OneCIE c(3, p);
  for (int k = 1; k <= 100; ++k) {
    std::vector<double> x = c.X;
    for (int node = 1; node < 3; ++node)
      for (int i = 0; i < 3; ++i) x[3 * (3 + node) + i] += 1.5 * dh * k / 100 * c.n[i];
    c.e.update(x.data(), 0.0);
  }
  const double mean = (c.e.state[0].D + c.e.state[1].D + c.e.state[2].D) / 3;
  EXPECT_EQ(c.e.state[0].D, 0.0);
  EXPECT_GT(std::min(c.e.state[1].D, c.e.state[2].D), Ds);
  EXPECT_LT(mean, Ds);
  EXPECT_EQ(c.e.softened[0], 1) << "mean D = " << mean;
  EXPECT_FALSE(c.e.broken[0]);
}

TEST(CohesiveElement, BadInputIsRefusedNamingTheProblem) {
  coh::Params p = material();
  std::vector<double> X(18, 0.0);
  X[3] = 1; X[7] = 1; X[12] = 1; X[16] = 1;  // two coincident triangles
  std::vector<std::int32_t> nodes = {0, 1, 2, 3, 4, 5};
  cohesive::Elements e;
  e.setup(nodes.data(), 1, 3, X.data(), 6);
  double ft = -1.0;
  try {
    e.set_material(p, &ft, &p.c, &p.GIc, &p.GIIc);
    FAIL() << "negative f_t accepted";
  } catch (const std::invalid_argument& err) {
    EXPECT_NE(std::string(err.what()).find("CIE 0: fdem::cohesive::Params: ft"), std::string::npos) << err.what();
  }
  p.kn = 0.0;  // alpha <= 0 gives kn <= 0
  EXPECT_THROW(e.set_material(p, &p.ft, &p.c, &p.GIc, &p.GIIc), std::invalid_argument);
  std::vector<double> Y = X;
  Y[9] += 1e-3;  // side B node 0 moved: pairs do not coincide
  cohesive::Elements g;
  try {
    g.setup(nodes.data(), 1, 3, Y.data(), 6);
    FAIL() << "non-coincident pair accepted";
  } catch (const std::invalid_argument& err) {
    EXPECT_NE(std::string(err.what()).find("do not coincide"), std::string::npos) << err.what();
  }
  std::vector<std::int32_t> self = {0, 1, 2, 0, 4, 5};
  EXPECT_THROW(g.setup(self.data(), 1, 3, X.data(), 6), std::invalid_argument);
  std::vector<std::int32_t> out_of_range = {0, 1, 2, 3, 4, 9};
  EXPECT_THROW(g.setup(out_of_range.data(), 1, 3, X.data(), 6), std::invalid_argument);
  EXPECT_THROW(g.setup(nodes.data(), 1, 4, X.data(), 6), std::invalid_argument);
}

namespace {
// Random CIEs (P1 or P2 facets on random triangles, some nodes shared) and random steps that
// open, close, shear, soften and break them.
struct RandomCIEs {
  int nfn, n_cie;
  std::ptrdiff_t n_nodes;
  std::vector<double> X, ft, cc, G1, G2;
  std::vector<std::int32_t> nodes;
  std::vector<std::vector<double>> dx;
  RandomCIEs(int nfn_, int n_cie_, int n_steps, double amplitude, std::uint64_t seed) : nfn(nfn_), n_cie(n_cie_) {
    std::mt19937_64 gen(seed);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    n_nodes = 2 * nfn * n_cie;
    X.resize(3 * n_nodes);
    nodes.resize(2 * nfn * n_cie);
    for (int c = 0; c < n_cie; ++c) {
      Vector3d o(U(gen), U(gen), U(gen)), a(0.01 * U(gen) + 0.005, 0.002 * U(gen), 0), b(0.002 * U(gen), 0.01 * U(gen) + 0.005, 0.001 * U(gen));
      Vector3d v[6] = {o, o + a, o + b, o + 0.5 * a, o + 0.5 * (a + b), o + 0.5 * b};
      for (int side = 0; side < 2; ++side)
        for (int k = 0; k < nfn; ++k) {
          const int id = (2 * c + side) * nfn + k;
          nodes[id] = id;
          for (int i = 0; i < 3; ++i) X[3 * id + i] = v[k][i];
        }
    }
    for (int c = 1; c < n_cie; c += 2)  // CIE c shares its side-A vertices with CIE c - 1
      for (int k = 0; k < 3; ++k) {
        const int id = (2 * c) * nfn + k, prev = (2 * (c - 1)) * nfn + k;
        for (int i = 0; i < 3; ++i) X[3 * id + i] = X[3 * prev + i];
        for (int i = 0; i < 3; ++i) X[3 * ((2 * c + 1) * nfn + k) + i] = X[3 * prev + i];
        nodes[id] = prev;
      }
    if (nfn == 6)
      for (int c = 1; c < n_cie; c += 2)
        for (int side = 0; side < 2; ++side) {
          const int base = (2 * c + side) * nfn;
          const int e[3][2] = {{0, 1}, {1, 2}, {2, 0}};
          for (int m = 0; m < 3; ++m)
            for (int i = 0; i < 3; ++i) X[3 * (base + 3 + m) + i] = 0.5 * (X[3 * nodes[base + e[m][0]] + i] + X[3 * nodes[base + e[m][1]] + i]);
        }
    const coh::Params p = material();
    G1.assign(n_cie, p.GIc);
    G2.assign(n_cie, p.GIIc);
    ft = cohesive::sample_lognormal(p.ft, 0.2, n_cie, 3);
    cc.resize(n_cie);
    for (int c = 0; c < n_cie; ++c) cc[c] = coh::cohesion_from_ft(ft[c], deg(50), 15.0);
    dx.assign(n_steps, std::vector<double>(3 * n_nodes));
    for (auto& step : dx) {
      for (auto& v : step) v = 0.1 * amplitude * (U(gen) - 0.5);
      for (int c = 0; c < n_cie; ++c) {
        const Vector3d common(amplitude * (U(gen) - 0.5), amplitude * (U(gen) - 0.5), amplitude * (U(gen) - 0.5));
        for (int k = 0; k < nfn; ++k)
          for (int i = 0; i < 3; ++i) step[3 * ((2 * c + 1) * nfn + k) + i] += common[i];
      }
    }
  }
  cohesive::Elements make() const {
    cohesive::Elements e;
    e.setup(nodes.data(), n_cie, nfn, X.data(), n_nodes);
    const coh::Params p = material();
    e.set_material(p, ft.data(), cc.data(), G1.data(), G2.data());
    return e;
  }
};

bool same_doubles(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (!(a[i] == b[i] || (std::isnan(a[i]) && std::isnan(b[i])))) return false;
  return true;
}

// Every history field, force and energy of two element sets are the same doubles.
void expect_same(const cohesive::Elements& a, const cohesive::Elements& b, const std::string& what) {
  EXPECT_TRUE(same_doubles(a.point_force, b.point_force)) << what << ": forces";
  EXPECT_TRUE(same_doubles(a.psi, b.psi)) << what << ": psi";
  EXPECT_TRUE(same_doubles(a.fracture_energy, b.fracture_energy)) << what << ": E_d";
  EXPECT_TRUE(same_doubles(a.friction_energy, b.friction_energy)) << what << ": E_f";
  EXPECT_TRUE(a.broken == b.broken) << what << ": broken";
  EXPECT_TRUE(a.free_face == b.free_face) << what << ": free faces";
  ASSERT_EQ(a.state.size(), b.state.size());
  std::size_t bad = 0;
  for (std::size_t i = 0; i < a.state.size(); ++i) {
    const coh::State &s = a.state[i], &g = b.state[i];
    const double x[14] = {s.D, s.delta_max, s.delta0, s.deltaf, s.mode_mix, s.GC, s.k_mix, s.t0_n, s.t0_shear, s.slip[0], s.slip[1], s.delta_prev[0], s.delta_prev[1], s.delta_prev[2]};
    const double y[14] = {g.D, g.delta_max, g.delta0, g.deltaf, g.mode_mix, g.GC, g.k_mix, g.t0_n, g.t0_shear, g.slip[0], g.slip[1], g.delta_prev[0], g.delta_prev[1], g.delta_prev[2]};
    bool eq = s.initiated == g.initiated;
    for (int j = 0; j < 14; ++j) eq = eq && (x[j] == y[j] || (std::isnan(x[j]) && std::isnan(y[j])));
    bad += !eq;
  }
  EXPECT_EQ(bad, 0u) << what << ": points with a different history";
}
}  // namespace

TEST(CohesiveElements, GatheredForcesAndEnergiesAreBitwiseIndependentOfTheThreadCount) {
  // 3000 P2 CIEs on random triangles sharing nodes; each step every node jitters by up to 1 um and
  // every CIE's side B moves by up to 10 um per component, so CIEs open, close, shear, soften
  // and break
  const RandomCIEs r(6, 3000, 5, 2e-5, 5);
  auto run = [&](int threads, std::vector<double>& f, double* energies) {
    omp_set_num_threads(threads);
    cohesive::Elements e = r.make();
    std::vector<double> x = r.X;
    f.assign(3 * r.n_nodes, 0.0);
    for (const auto& step : r.dx) {
      for (std::size_t d = 0; d < x.size(); ++d) x[d] += step[d];
      EXPECT_EQ(e.update(x.data(), 0.0), -1);
    }
    e.add_forces(f.data());
    energies[0] = e.stored_energy();
    energies[1] = e.fracture_dissipation();
    energies[2] = e.friction_dissipation();
    energies[3] = static_cast<double>(e.n_broken());
  };
  std::vector<double> f1, f2;
  double e1[4], e2[4];
  run(1, f1, e1);
  run(2, f2, e2);
  omp_set_num_threads(2);
  EXPECT_TRUE(f1 == f2) << "forces differ between 1 and 2 threads";
  for (int i = 0; i < 4; ++i) EXPECT_EQ(e1[i], e2[i]) << "energy term " << i;
  EXPECT_GT(e1[1], 0.0) << "the random walk did damage CIEs (all regimes exercised)";
  EXPECT_GT(e1[3], 0.0) << "and broke some";
  std::printf("[ measured ] 3000 P2 CIEs: %g broken, bitwise equal forces/energies on 1 and 2 threads\n", e1[3]);
}

TEST(CohesiveElements, BlockedFastKernelGivesTheSameDoublesAsThePerCIEReference) {
  // update() (blocks of 8, fast path, 2 lanes, threads) against update_reference() (one CIE at a
  // time, the general law everywhere), P1 and P2, from intact elastic steps to breakage, with a
  // CIE count that leaves a partial last block.
  for (int nfn : {3, 6})
    for (double amplitude : {2e-7, 2e-5}) {  // elastic (all fast), and damaging/breaking
      const RandomCIEs r(nfn, 1003, 6, amplitude, 11);
      cohesive::Elements fast = r.make(), ref = r.make();
      std::vector<double> x = r.X;
      int fast_points = 0;
      for (const auto& step : r.dx) {
        for (std::size_t d = 0; d < x.size(); ++d) x[d] += step[d];
        omp_set_num_threads(2);
        ASSERT_EQ(fast.update(x.data(), 0.5), -1);
        ASSERT_EQ(ref.update_reference(x.data(), 0.5), -1);
        for (const auto& s : ref.state) fast_points += !s.initiated;
      }
      char what_c[64];
      std::snprintf(what_c, sizeof what_c, "P%d, steps of %g m", nfn == 3 ? 1 : 2, amplitude);
      const std::string what = what_c;
      expect_same(fast, ref, what);
      std::vector<double> fa(3 * r.n_nodes, 0.0), fr(3 * r.n_nodes, 0.0);
      fast.add_forces(fa.data());
      ref.add_forces(fr.data());
      EXPECT_TRUE(fa == fr) << what << ": gathered forces";
      if (amplitude > 1e-6) {
        EXPECT_GT(ref.fracture_dissipation(), 0.0) << what;
        EXPECT_GT(ref.n_broken(), 0) << what;
      }
      std::printf("[ measured ] blocked kernel = reference, %s: %lld broken, %d of %zu point-steps virgin\n", what.c_str(),
                  static_cast<long long>(ref.n_broken()), fast_points, r.dx.size() * ref.state.size());
    }
}

TEST(CohesiveElements, BlockedFastKernelGivesTheReferenceDoublesForZeroAndRepeatedSeparations) {
  // The fast path's rarer lanes: the reference configuration (separations exact zeros) and
  // positions repeated from one step to the next, where a point in tension has a zero trial
  // friction stress and takes the return map instead of the open shortcut, next to lanes in
  // compression or with the shortcut.
  for (int nfn : {3, 6}) {
    const RandomCIEs r(nfn, 1003, 2, 2e-7, 13);
    cohesive::Elements fast = r.make(), ref = r.make();
    std::vector<double> x = r.X;
    const std::vector<double>* step[5] = {nullptr, &r.dx[0], nullptr, &r.dx[1], nullptr};  // nullptr: same x again
    long mixed = 0, tension_repeat = 0;
    for (int s = 0; s < 5; ++s) {
      if (step[s])
        for (std::size_t d = 0; d < x.size(); ++d) x[d] += (*step[s])[d];
      omp_set_num_threads(2);
      ASSERT_EQ(fast.update(x.data(), 0.0), -1);
      ASSERT_EQ(ref.update_reference(x.data(), 0.0), -1);
      expect_same(fast, ref, "P" + std::to_string(nfn == 3 ? 1 : 2) + ", step " + std::to_string(s));
      for (int c = 0; c + 1 < r.n_cie; c += 2)
        for (int k = 0; k < nfn; ++k) {
          const double a = ref.state[c * nfn + k].delta_prev[0], b = ref.state[(c + 1) * nfn + k].delta_prev[0];
          mixed += (a < 0.0) != (b < 0.0);
        }
      for (const auto& st : ref.state) tension_repeat += s == 2 && !(st.delta_prev[0] < 0.0);
    }
    std::printf("[ measured ] blocked kernel = reference, P%d, zero and repeated separations: %ld lane pairs open/closed, "
                "%ld tension points with zero trial friction stress\n",
                nfn == 3 ? 1 : 2, mixed, tension_repeat);
    EXPECT_GT(mixed, 100);
    EXPECT_GT(tension_repeat, 100);
  }
}

TEST(CohesiveElements, ACollapsedMidSurfaceInsideABlockIsReportedAndTheOthersUpdated) {
  for (int nfn : {3, 6}) {
    const RandomCIEs r(nfn, 20, 1, 2e-7, 5);
    cohesive::Elements fast = r.make(), ref = r.make();
    std::vector<double> x = r.X;
    for (std::size_t d = 0; d < x.size(); ++d) x[d] += r.dx[0][d];
    // CIEs 13 and 17 (inside the second and third blocks): every node of side A and B to one point
    for (int c : {13, 17})
      for (int side = 0; side < 2; ++side)
        for (int k = 0; k < nfn; ++k)
          for (int i = 0; i < 3; ++i) x[3 * r.nodes[(2 * c + side) * nfn + k] + i] = 0.5 + 0.1 * i;
    omp_set_num_threads(2);
    EXPECT_EQ(fast.update(x.data(), 0.0), 13) << "the lowest collapsed CIE";
    EXPECT_EQ(ref.update_reference(x.data(), 0.0), 13);
    expect_same(fast, ref, "collapsed CIEs 13, 17, nfn " + std::to_string(nfn));
    for (int c : {13, 17}) EXPECT_EQ(fast.state[c * nfn].delta_prev[0], 0.0) << "a collapsed CIE is not updated";
    EXPECT_NE(fast.state[14 * nfn].delta_prev[0], 0.0) << "the CIEs after a collapsed one are";
  }
}

TEST(CohesiveElements, TimeStepBoundIsAboveTheTrueHighestFrequency) {
  // One CIE with random nodal masses: the bound of omega_max^2 must not be below the exact one
  // (dense eigenvalues of M^-1/2 K M^-1/2), and the single-spring formula must not exceed it.
  // (A mesh with nodes shared by several CIEs is checked in tests/physics/test_cohesive_model.py.)
  const coh::Params p = material();
  OneCIE c(3, p);
  std::mt19937_64 gen(2);
  std::uniform_real_distribution<double> U(0.5, 2.0);
  std::vector<double> m(6);
  for (auto& v : m) v = 1e-3 * U(gen);
  const double bound = c.e.omega2_bound(m.data());
  const double single = c.e.omega2_single_spring(m.data());
  // exact: K of the CIE (nodal springs kn along n, ks in the plane), M^-1/2 K M^-1/2
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(18, 18);
  const Eigen::Matrix3d S0 = p.kn * c.n * c.n.transpose() + p.ks * (Eigen::Matrix3d::Identity() - c.n * c.n.transpose());
  for (int k = 0; k < 3; ++k) {
    const Eigen::Matrix3d S = c.e.weight[k] * S0;
    const int a = 3 * k, b = 3 * (3 + k);
    K.block<3, 3>(a, a) += S; K.block<3, 3>(b, b) += S;
    K.block<3, 3>(a, b) -= S; K.block<3, 3>(b, a) -= S;
  }
  Eigen::VectorXd s(18);
  for (int i = 0; i < 18; ++i) s(i) = 1.0 / std::sqrt(m[i / 3]);
  const Eigen::MatrixXd Am = s.asDiagonal() * K * s.asDiagonal();
  const double exact = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(Am).eigenvalues().maxCoeff();
  std::printf("[ measured ] single CIE: omega^2 exact %.4e, bound %.4e (x%.3f), single-spring %.4e\n", exact, bound, bound / exact, single);
  EXPECT_GE(bound, exact * (1 - 1e-12));
  EXPECT_LE(single, exact * (1 + 1e-12));
}

TEST(CohesiveSolver, TwoTetsPulledApartBreakTheirCIEWithEnergyBalance) {
  // Two P1 tets on either side of the facet (0,0,0), (L,0,0), (0,L,0): broken layout, 8 nodes.
  // The apexes are pulled apart along z at a constant speed until the CIE is removed.
  const double L = 0.01, E = 40e9, nu = 0.2, rho = 2700.0;
  std::vector<double> X = {0, 0, 0, L, 0, 0, 0, L, 0, 0.3 * L, 0.3 * L, -L,   // cell A (below)
                           0, 0, 0, L, 0, 0, 0, L, 0, 0.3 * L, 0.3 * L, L};   // cell B (above)
  std::vector<std::int32_t> cells = {0, 2, 1, 3, 4, 5, 6, 7};  // both positively oriented
  const double g[12] = {-1, -1, -1, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  const double w[1] = {1.0 / 6.0};
  bulk::Elements b;
  b.setup(cells.data(), 2, 4, X.data(), 8, g, w, 1);
  const double mu = E / (2 * (1 + nu)), lam = E * nu / ((1 + nu) * (1 - 2 * nu));
  const double mus[2] = {mu, mu}, lams[2] = {lam, lam};
  b.set_material(bulk::hyperelastic::Law::NeoHookean, mus, lams);
  std::vector<double> mass(8);
  for (int n = 0; n < 8; ++n) mass[n] = rho * b.volume[n / 4] / 4;
  // the facet: side A = cell 0 nodes (0, 1, 2) with (x1-x0)x(x2-x0) = +z toward cell B
  std::vector<std::int32_t> nodes = {0, 1, 2, 4, 5, 6};
  coh::Params p = material();
  p.kn = 50 * E / L;  // alpha = 50, l_e = L
  p.ks = 50 * mu / L;
  auto cie = std::make_shared<cohesive::Elements>();
  cie->setup(nodes.data(), 1, 3, X.data(), 8);
  cie->set_material(p, &p.ft, &p.c, &p.GIc, &p.GIIc);
  const cohesive::Elements& e = *cie;
  solver::ExplicitSolver s({b}, mass.data(), X.data());
  s.add_term(cie);
  // stable step: bulk element bound + CIE bound (Weyl)
  std::vector<double> me(8);
  for (int n = 0; n < 8; ++n) me[n] = mass[n];
  const std::vector<double> om = s.blocks[0].element_omega2(me.data());
  const double w2 = std::max(om[0], om[1]) + e.omega2_bound(mass.data());
  s.dt = 0.5 * 2.0 / std::sqrt(w2);
  const std::int64_t dofs[2] = {3 * 3 + 2, 3 * 7 + 2};
  const double vel[2] = {-0.05, 0.05};
  s.set_prescribed(dofs, vel, 2);
  s.mass_damping = 0.0;
  s.initialise();
  std::int64_t steps = 0;
  double worst = 0.0;
  while (!e.broken[0] && steps < 2000000) {
    s.advance(100);
    steps += 100;
    const solver::EnergyTerms en = s.energies();
    const double gap = en.work + en.initial - en.strain - en.kinetic - en.fracture - en.friction - en.damping;
    if (en.work > 0.1 * p.GIc * 0.5 * L * L) worst = std::max(worst, std::abs(gap) / en.work);
  }
  ASSERT_TRUE(e.broken[0]);
  const solver::EnergyTerms en = s.energies();
  double GCA = 0.0;
  for (int k = 0; k < 3; ++k) GCA += e.weight[k] * e.state[k].GC;
  const double A = 0.5 * L * L;
  std::printf("[ measured ] two tets pulled apart (%lld steps): E_d / sum(w G_C) - 1 = %.1e, E_d/(G_IC A) = %.4f, max |balance|/W = %.1e\n",
              static_cast<long long>(steps), en.fracture / GCA - 1, en.fracture / (p.GIc * A), worst);
  EXPECT_NEAR(en.fracture / GCA, 1.0, 0.01);
  EXPECT_NEAR(en.fracture / (p.GIc * A), 1.0, 0.05) << "nearly pure mode I";
  EXPECT_LT(worst, 0.01) << "energy balance within 1 % of W";
  EXPECT_EQ(e.free_face[0], 1);
}
