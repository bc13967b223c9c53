// fdem::contact — narrow-phase potential-function contact between two linear tetrahedra
// (tet_tet_contact), and between a linear tetrahedron and a rigid plane (tet_plane_contact).
// Paper Sect. 2.1; formulation after Munjiza (docs/sources.md [S14], [S16]): each tet T has the
// potential phi_T = 4 min_k lambda^T_k (0 on its boundary, 1 at its centroid); the pair energy is
// U = eps_p int_{A∩B} (phi_a + phi_b) dV, and the nodal forces are f = -dU/dx exactly (the
// default; NodalDistribution::MunjizaSurface gives Munjiza's own distribution for comparison).
// Integration exact: the overlap is clipped as a polyhedron (the idea of r3d, [S17]) and split
// among the sub-tets of each tet by planar polygon splits ([S18]). Platen: U = k int_{A∩H} d dV.
// Conventions: forces act on the nodes (they enter Eq. 1 as F_c) and push the tets apart;
// `normal` points from a to b. Units: eps_p [Pa], k [Pa/m], forces N, energies J.
// Robust: exact touching and separated tets give exactly zero; degenerate input gives zero forces
// and `degenerate` = true.
// Threads: header-only, fixed-size stack storage, no heap, no static state: safe in OpenMP loops.
// Doc: docs/contact-potential.md.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <limits>

namespace fdem {
namespace contact {

using Mat34 = Eigen::Matrix<double, 3, 4>;

/// The largest, over the 8 faces of the two tets, of the smallest signed distance of the other
/// tet's nodes outside the face's plane: > 0 bounds their distance from below (a separating
/// plane); <= 0 or NaN (a flat face) says nothing.
inline double tet_face_separation(const Mat34& a, const Mat34& b) {
  double best = -std::numeric_limits<double>::infinity();
  for (int side = 0; side < 2; ++side) {
    const Mat34& y = side == 0 ? a : b;
    const Mat34& o = side == 0 ? b : a;
    for (int f = 0; f < 4; ++f) {
      const Eigen::Vector3d p0 = y.col((f + 1) % 4), u = y.col((f + 2) % 4) - p0, w = y.col((f + 3) % 4) - p0;
      Eigen::Vector3d n = u.cross(w);
      n /= n.norm();
      if (!n.allFinite()) continue;  // a flat face has no plane
      if (n.dot(y.col(f) - p0) > 0.0) n = -n;
      double m = std::numeric_limits<double>::infinity();
      for (int k = 0; k < 4; ++k) {
        const double dk = n.dot(o.col(k) - p0);
        m = dk < m ? dk : (dk == dk ? m : -std::numeric_limits<double>::infinity());  // a NaN node: no bound
      }
      if (m > best) best = m;
    }
  }
  return best;
}

/// The separating axis of two tets with the widest gap, among the 8 face normals and the 36
/// cross products of an edge of a with an edge of b (for convex polyhedra these axes suffice:
/// disjoint tets have a separating one). n is a unit vector with n.x_a <= n.x_b - gap on all
/// nodes; returns the gap (> 0: apart by that distance along n; <= 0: no separating axis, n
/// undefined). Parallel edges and flat faces give no axis.
inline double tet_separating_axis(const Mat34& a, const Mat34& b, Eigen::Vector3d& n) {
  static constexpr int kEdge[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  double best = -std::numeric_limits<double>::infinity();
  const auto try_axis = [&](Eigen::Vector3d m) {
    const double len = m.norm();
    if (!(len > 0.0) || !std::isfinite(len)) return;
    m /= len;
    const Eigen::Vector4d pa = (m.transpose() * a).transpose(), pb = (m.transpose() * b).transpose();
    const double up = pb.minCoeff() - pa.maxCoeff(), down = pa.minCoeff() - pb.maxCoeff();
    if (up > best) {
      best = up;
      n = m;
    }
    if (down > best) {
      best = down;
      n = -m;
    }
  };
  for (int side = 0; side < 2; ++side) {
    const Mat34& y = side == 0 ? a : b;
    for (int f = 0; f < 4; ++f)
      try_axis((y.col((f + 2) % 4) - y.col((f + 1) % 4)).cross(y.col((f + 3) % 4) - y.col((f + 1) % 4)));
  }
  for (const auto& ea : kEdge) {
    const Eigen::Vector3d u = a.col(ea[1]) - a.col(ea[0]);
    // near-parallel edges: their cross product is round-off (no axis; a face normal covers them)
    const double lu = u.norm();
    for (const auto& eb : kEdge) {
      const Eigen::Vector3d w = b.col(eb[1]) - b.col(eb[0]);
      const Eigen::Vector3d c = u.cross(w);
      if (c.norm() > 1e-9 * lu * w.norm()) try_axis(c);
    }
  }
  return best;
}

/// Which nodal distribution of the (common) contact force field tet_tet_contact returns.
enum class NodalDistribution {
  EnergyConsistent,  ///< f = -dU/dx exactly (default; needed by the energy balance)
  MunjizaSurface,    ///< Munjiza (2004) Sect. 2.6: f = -dU/dx + eps_p Phi_T grad(lambda^T_k)
};

/// Result of one tet-tet interaction. All zero / false when the tets do not overlap.
struct TetPairResult {
  Mat34 f_a = Mat34::Zero();  ///< nodal contact forces on tet a [N] (column k = node k)
  Mat34 f_b = Mat34::Zero();  ///< nodal contact forces on tet b [N]
  double energy = 0.0;        ///< U = eps_p int_P (phi_a + phi_b) dV [J]  (= energy_a + energy_b)
  double energy_a = 0.0;      ///< eps_p int_P phi_a dV [J]
  double energy_b = 0.0;      ///< eps_p int_P phi_b dV [J]
  double overlap_volume = 0.0;                   ///< |P| = |A ∩ B| [m^3]
  Eigen::Vector3d force_b = Eigen::Vector3d::Zero();  ///< resultant on b [N] (= -resultant on a)
  double normal_force = 0.0;  ///< |force_b| [N]
  /// Unit vector along force_b (points from a towards b; the force on a is -normal_force*normal).
  /// Zero when the resultant vanishes to round-off (e.g. two coincident identical tets).
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  Eigen::Vector3d contact_point = Eigen::Vector3d::Zero();  ///< centroid of P [m]
  bool in_contact = false;   ///< overlap_volume > 0
  bool degenerate = false;   ///< a tet is flat (|6V| <= 1e-12 l^3) or clipping ran out of storage
};

/// Result of one tet-platen interaction. All zero / false when the tet does not penetrate.
struct PlaneContactResult {
  Mat34 f = Mat34::Zero();   ///< nodal forces on the tet [N]; the platen takes -force
  double energy = 0.0;       ///< U = k int_{A∩H} d dV [J], d = penetration depth
  double penetration_volume = 0.0;  ///< |A ∩ H| [m^3]
  Eigen::Vector3d force = Eigen::Vector3d::Zero();  ///< resultant on the tet = k |A∩H| n [N]
  double normal_force = 0.0;  ///< force . n = k |A∩H| [N]
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  ///< the plane's unit normal (into allowed side)
  Eigen::Vector3d contact_point = Eigen::Vector3d::Zero();  ///< centroid of A ∩ H [m]
  bool in_contact = false;
  bool degenerate = false;  ///< flat tet (|6V| <= 1e-12 l^3)
};

namespace detail {

/// Convex polyhedron as a vertex graph in which every vertex has exactly three neighbours.
/// nb[v] lists them so that, arriving at v from nb[v][j], the next vertex on the same face (faces
/// traversed counter-clockwise seen from outside) is nb[v][(j+1)%3]. x[v] = position.
struct Polyhedron {
  static constexpr int kMaxVerts = 48;  // tet ∩ 4 half-spaces: <= 12, +8 scratch while clipping
  double x[kMaxVerts][3];
  int nb[kMaxVerts][3];
  int nv = 0;

  /// Tetrahedron with vertices 0..3; positive = det[x1-x0, x2-x0, x3-x0] > 0.
  void set_tet(const Mat34& X, bool positive) {
    static constexpr int kPos[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
    static constexpr int kNeg[4][3] = {{1, 3, 2}, {0, 2, 3}, {0, 3, 1}, {0, 1, 2}};
    nv = 4;
    for (int v = 0; v < 4; ++v)
      for (int k = 0; k < 3; ++k) {
        nb[v][k] = positive ? kPos[v][k] : kNeg[v][k];
        x[v][k] = X(k, v);
      }
  }
};

inline int slot_of(const int* nb, int u) { return nb[0] == u ? 0 : (nb[1] == u ? 1 : 2); }

/// Keeps the part of p where s(x) > 0 (s affine). Returns false if storage ran out (p emptied).
template <class S>
inline bool clip(Polyhedron& p, S&& s_of) {
  constexpr int kMax = Polyhedron::kMaxVerts;
  const int onv = p.nv;
  if (onv == 0) return true;
  double s[kMax];
  int nkeep = 0;
  for (int v = 0; v < onv; ++v) {
    s[v] = s_of(p.x[v]);
    if (s[v] > 0.0) ++nkeep;
  }
  if (nkeep == onv) return true;
  if (nkeep == 0) {
    p.nv = 0;
    return true;
  }
  // New vertex on every edge (kept v, clipped u): v's slot now points to it, its slot 0 to v.
  int nv = onv;
  for (int v = 0; v < onv; ++v) {
    if (!(s[v] > 0.0)) continue;
    for (int k = 0; k < 3; ++k) {
      const int u = p.nb[v][k];
      if (s[u] > 0.0) continue;
      if (nv >= kMax) {
        p.nv = 0;
        return false;
      }
      const double den = s[v] - s[u];  // > 0
      const double wv = -s[u] / den, wu = s[v] / den;
      for (int n = 0; n < 3; ++n) p.x[nv][n] = wv * p.x[v][n] + wu * p.x[u][n];
      p.nb[nv][0] = v;
      p.nb[v][k] = nv;
      ++nv;
    }
  }
  // Link the cap: from new vertex w walk the face entered through (w -> v) until the next new
  // vertex y; the cap edge y -> w closes that face, so w.nb[2] = y and y.nb[1] = w.
  for (int w = onv; w < nv; ++w) {
    int prev = w, cur = p.nb[w][0];
    for (int guard = 0;; ++guard) {
      if (guard > kMax) {
        p.nv = 0;
        return false;
      }
      const int next = p.nb[cur][(slot_of(p.nb[cur], prev) + 1) % 3];
      if (next >= onv) {
        p.nb[w][2] = next;
        p.nb[next][1] = w;
        break;
      }
      prev = cur;
      cur = next;
    }
  }
  // Compact: drop clipped vertices, renumber.
  int map[kMax];
  int cnt = 0;
  for (int v = 0; v < nv; ++v) map[v] = (v >= onv || s[v] > 0.0) ? cnt++ : -1;
  for (int v = 0; v < nv; ++v) {
    const int t = map[v];
    if (t < 0) continue;
    if (t != v) {
      for (int n = 0; n < 3; ++n) p.x[t][n] = p.x[v][n];
    }
    for (int k = 0; k < 3; ++k) p.nb[t][k] = map[p.nb[v][k]];
  }
  p.nv = cnt;
  return true;
}

/// Volume of p; m = first moment int x dV. The polyhedron is cut into tets (vertex 0 and the fan
/// triangles of each face); int_T x = |T| * mean of T's vertices.
inline double moments(const Polyhedron& p, double* m) {
  constexpr int kMax = Polyhedron::kMaxVerts;
  m[0] = m[1] = m[2] = 0.0;
  if (p.nv < 4) return 0.0;
  bool used[kMax][3];
  for (int v = 0; v < p.nv; ++v) used[v][0] = used[v][1] = used[v][2] = false;
  const double* r = p.x[0];
  double vol6 = 0.0;
  for (int v0 = 0; v0 < p.nv; ++v0) {
    for (int k0 = 0; k0 < 3; ++k0) {
      if (used[v0][k0]) continue;
      used[v0][k0] = true;
      int prev = v0, cur = p.nb[v0][k0];
      for (int guard = 0; guard <= kMax; ++guard) {
        const int k = (slot_of(p.nb[cur], prev) + 1) % 3;
        used[cur][k] = true;
        const int next = p.nb[cur][k];
        if (next == v0) break;
        const double* a = p.x[v0];
        const double* b = p.x[cur];
        const double* c = p.x[next];
        const double ax = a[0] - r[0], ay = a[1] - r[1], az = a[2] - r[2];
        const double bx = b[0] - r[0], by = b[1] - r[1], bz = b[2] - r[2];
        const double cx = c[0] - r[0], cy = c[1] - r[1], cz = c[2] - r[2];
        const double t6 = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx);
        vol6 += t6;
        for (int n = 0; n < 3; ++n) m[n] += t6 * (r[n] + a[n] + b[n] + c[n]);
        prev = cur;
        cur = next;
      }
    }
  }
  for (int n = 0; n < 3; ++n) m[n] /= 24.0;
  return vol6 / 6.0;
}

/// Calls face(idx, n) for every face of p with its vertex indices, counter-clockwise seen from
/// outside. Returns false if the vertex graph is inconsistent (never for clip() output).
template <class F>
inline bool for_each_face(const Polyhedron& p, F&& face) {
  constexpr int kMax = Polyhedron::kMaxVerts;
  bool used[kMax][3];
  for (int v = 0; v < p.nv; ++v) used[v][0] = used[v][1] = used[v][2] = false;
  int idx[kMax + 1];
  for (int v0 = 0; v0 < p.nv; ++v0) {
    for (int k0 = 0; k0 < 3; ++k0) {
      if (used[v0][k0]) continue;
      used[v0][k0] = true;
      int n = 0;
      idx[n++] = v0;
      int prev = v0, cur = p.nb[v0][k0];
      for (;;) {
        if (n > kMax) return false;
        idx[n++] = cur;
        const int k = (slot_of(p.nb[cur], prev) + 1) % 3;
        used[cur][k] = true;
        const int next = p.nb[cur][k];
        if (next == v0) break;
        prev = cur;
        cur = next;
      }
      if (!face(static_cast<const int*>(idx), n)) return false;
    }
  }
  return true;
}

/// Planar convex polygon (vertex positions), fixed storage.
struct Polygon {
  static constexpr int kMaxVerts = 32;
  double x[kMaxVerts][3];
  int n = 0;
};

/// Plane function s(x) = w . x + w0.
struct Plane {
  double w0, w1, w2, w3;
  double operator()(const double* x) const { return w0 * x[0] + w1 * x[1] + w2 * x[2] + w3; }
};

/// Splits polygon in by s: pos = part with s > 0, neg = the rest (Sutherland-Hodgman, one pass).
/// Returns 1 if in lies entirely in s > 0 (pos, neg untouched), 2 if entirely in s <= 0, 0 if
/// split, -1 if storage ran out. Crossing points are interpolated from the vertex with s > 0
/// towards the other, so an edge shared by two faces gives bitwise the same point.
inline int split_polygon(const Polygon& in, const Plane& pl, Polygon& pos, Polygon& neg) {
  const int n = in.n;
  double s[Polygon::kMaxVerts];
  int np = 0;
  for (int i = 0; i < n; ++i) {
    s[i] = pl(in.x[i]);
    np += s[i] > 0.0;
  }
  if (np == n) return 1;
  if (np == 0) return 2;
  pos.n = neg.n = 0;
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1 == n) ? 0 : i + 1;
    const bool ki = s[i] > 0.0, kj = s[j] > 0.0;
    Polygon& o = ki ? pos : neg;
    if (o.n >= Polygon::kMaxVerts) return -1;
    o.x[o.n][0] = in.x[i][0];
    o.x[o.n][1] = in.x[i][1];
    o.x[o.n][2] = in.x[i][2];
    ++o.n;
    if (ki != kj) {
      if (pos.n >= Polygon::kMaxVerts || neg.n >= Polygon::kMaxVerts) return -1;
      const int v = ki ? i : j, u = ki ? j : i;
      const double den = s[v] - s[u];
      const double wv = -s[u] / den, wu = s[v] / den;
      for (int q = 0; q < 3; ++q) {
        const double y = wv * in.x[v][q] + wu * in.x[u][q];
        pos.x[pos.n][q] = y;
        neg.x[neg.n][q] = y;
      }
      ++pos.n;
      ++neg.n;
    }
  }
  return 0;
}

/// Adds the cone from apex over polygon p: 6 x signed volume to v6, 24 x first moment to m24.
inline void add_cone(const double* apex, const Polygon& p, double& v6, double* m24) {
  if (p.n < 3) return;
  const double ax = p.x[0][0] - apex[0], ay = p.x[0][1] - apex[1], az = p.x[0][2] - apex[2];
  for (int t = 1; t + 1 < p.n; ++t) {
    const double bx = p.x[t][0] - apex[0], by = p.x[t][1] - apex[1], bz = p.x[t][2] - apex[2];
    const double cx = p.x[t + 1][0] - apex[0], cy = p.x[t + 1][1] - apex[1],
                 cz = p.x[t + 1][2] - apex[2];
    const double t6 = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx);
    v6 += t6;
    m24[0] += t6 * (4.0 * apex[0] + ax + bx + cx);
    m24[1] += t6 * (4.0 * apex[1] + ay + by + cy);
    m24[2] += t6 * (4.0 * apex[2] + az + bz + cz);
  }
}

/// Distributes a face polygon among the four sub-tets S_i = {lambda_i < lambda_m, m != i} of a
/// tet by a knock-out tournament of splits (0|1, then winner vs 2 or 3 ...; at most 7 splits) and
/// adds each piece as a cone from the tet's centroid to the accumulators of its sub-tet.
struct SubTetSplitter {
  Plane pl[4][4];  // pl[a][b]: lambda_b - lambda_a (> 0 where lambda_a < lambda_b)
  const double* apex = nullptr;
  double v6[4] = {0, 0, 0, 0};
  double m24[4][3] = {};
  Polygon buf[4];
  bool ok = true;

  void init(const Eigen::Matrix<double, 4, 3>& G, const Eigen::Vector4d& c, const double* apex_) {
    apex = apex_;
    for (int a = 0; a < 4; ++a)
      for (int b = 0; b < 4; ++b)
        pl[a][b] = Plane{G(b, 0) - G(a, 0), G(b, 1) - G(a, 1), G(b, 2) - G(a, 2), c(b) - c(a)};
  }
  void leaf(const Polygon& p, int r) { add_cone(apex, p, v6[r], m24[r]); }
  // p has candidates {a, b}
  void duel(const Polygon& p, int a, int b) {
    const int code = split_polygon(p, pl[a][b], buf[2], buf[3]);
    if (code < 0) ok = false;
    else if (code == 1) leaf(p, a);
    else if (code == 2) leaf(p, b);
    else {
      leaf(buf[2], a);
      leaf(buf[3], b);
    }
  }
  // p has candidates {a, 2, 3} (a already beat the other of 0/1)
  void semi(const Polygon& p, int a) {
    const int code = split_polygon(p, pl[a][2], buf[0], buf[1]);
    if (code < 0) ok = false;
    else if (code == 1) duel(p, a, 3);
    else if (code == 2) duel(p, 2, 3);
    else {
      duel(buf[0], a, 3);
      duel(buf[1], 2, 3);
    }
  }
  void run(const Polygon& face, Polygon& h0, Polygon& h1) {
    const int code = split_polygon(face, pl[0][1], h0, h1);
    if (code < 0) ok = false;
    else if (code == 1) semi(face, 0);
    else if (code == 2) semi(face, 1);
    else {
      semi(h0, 0);
      semi(h1, 1);
    }
  }
};

/// Barycentric map of a tet in a local frame: lambda(x) = G x + c; rows of G = grad lambda_k.
struct Bary {
  Eigen::Matrix<double, 4, 3> G;
  Eigen::Vector4d c;
  double det = 0.0;  // det[x1-x0, x2-x0, x3-x0] = 6 V (signed)
  double inv_h = 0.0;  // max_k |grad lambda_k| = 1 / (smallest height)
  bool ok = false;

  explicit Bary(const Mat34& X) {
    Eigen::Matrix3d J;
    J.col(0) = X.col(1) - X.col(0);
    J.col(1) = X.col(2) - X.col(0);
    J.col(2) = X.col(3) - X.col(0);
    det = J.determinant();
    const double l = std::max({J.col(0).norm(), J.col(1).norm(), J.col(2).norm(),
                               (X.col(2) - X.col(1)).norm(), (X.col(3) - X.col(1)).norm(),
                               (X.col(3) - X.col(2)).norm()});
    if (!(std::abs(det) > 1e-12 * l * l * l)) return;  // flat, or NaN
    const Eigen::Matrix3d Ji = J.inverse();
    G.row(1) = Ji.row(0);
    G.row(2) = Ji.row(1);
    G.row(3) = Ji.row(2);
    G.row(0) = -(Ji.row(0) + Ji.row(1) + Ji.row(2));
    c = -G * X.col(0);
    c(0) += 1.0;
    for (int k = 0; k < 4; ++k) inv_h = std::max(inv_h, G.row(k).norm());
    ok = true;
  }
  Eigen::Vector4d operator()(const Eigen::Vector3d& x) const { return G * x + c; }
};

}  // namespace detail

/// Symmetric potential contact between linear tets a and b (nodes = columns of xa, xb).
/// eps_p [Pa] is the penalty; U = eps_p int_{A∩B} (phi_a + phi_b) dV with phi = 4 min(lambda).
/// The result does not depend on which tet is called a (swapping a and b swaps f_a and f_b,
/// flips the normal, and leaves the rest unchanged, to round-off). Either vertex orientation
/// is accepted.
inline TetPairResult tet_tet_contact(const Mat34& xa, const Mat34& xb, double eps_p,
                                     NodalDistribution dist = NodalDistribution::EnergyConsistent) {
  using Eigen::Vector3d;
  using Eigen::Vector4d;
  TetPairResult res;

  // Bounding boxes (touching boxes: overlap volume is zero).
  {
    const Vector3d amin = xa.rowwise().minCoeff(), amax = xa.rowwise().maxCoeff();
    const Vector3d bmin = xb.rowwise().minCoeff(), bmax = xb.rowwise().maxCoeff();
    for (int d = 0; d < 3; ++d)
      if (!(amax(d) > bmin(d) && bmax(d) > amin(d))) return res;
  }

  // Local frame about the mean of the 8 nodes (symmetric in a, b).
  const Vector3d o = 0.125 * (xa.rowwise().sum() + xb.rowwise().sum());
  const Mat34 Xa = xa.colwise() - o;
  const Mat34 Xb = xb.colwise() - o;
  const detail::Bary ba(Xa), bb(Xb);
  if (!ba.ok || !bb.ok) {
    res.degenerate = true;
    return res;
  }

  // Touch tolerances in barycentric units: rounding of lambda^a, lambda^b evaluated in the local
  // frame (extent L), tau = 16 eps_mach (1 + L / h). Nodes shared bitwise by the two tets stay
  // bitwise shared in the local frame, so exact touching is recognised whatever |o| is.
  const double ext = std::max(Xa.cwiseAbs().maxCoeff(), Xb.cwiseAbs().maxCoeff());
  constexpr double kRound = 16.0 * std::numeric_limits<double>::epsilon();
  const double tau_a = kRound * (1.0 + ext * ba.inv_h);
  const double tau_b = kRound * (1.0 + ext * bb.inv_h);

  // Barycentrics of each tet's nodes in the other tet; face-plane separation (exact early exit).
  Eigen::Matrix4d lb_at_a, la_at_b;  // column k: lambda^b(xa_k), lambda^a(xb_k)
  for (int k = 0; k < 4; ++k) {
    lb_at_a.col(k) = bb(Xa.col(k));
    la_at_b.col(k) = ba(Xb.col(k));
  }
  if ((lb_at_a.rowwise().maxCoeff().array() <= tau_b).any()) return res;
  if ((la_at_b.rowwise().maxCoeff().array() <= tau_a).any()) return res;

  // P starts as A shrunk about its centroid to A' = {lambda^a >= tau_a} (local frame).
  detail::Polyhedron P;
  const Vector3d apex_a = 0.25 * Xa.rowwise().sum(), apex_b = 0.25 * Xb.rowwise().sum();
  P.set_tet((((1.0 - 4.0 * tau_a) * (Xa.colwise() - apex_a)).colwise() + apex_a).eval(), ba.det > 0.0);
  // P = A' ∩ B',  B' = {lambda^b >= tau_b}.
  for (int j = 0; j < 4 && P.nv > 0; ++j) {
    const double g0 = bb.G(j, 0), g1 = bb.G(j, 1), g2 = bb.G(j, 2), g3 = bb.c(j) - tau_b;
    if (!detail::clip(P, [=](const double* x) { return g0 * x[0] + g1 * x[1] + g2 * x[2] + g3; })) {
      res.degenerate = true;
      return res;
    }
  }
  if (P.nv == 0) return res;
  double mP[3];
  const double vol = detail::moments(P, mP);
  if (!(vol > 0.0)) return res;
  const Vector3d momP(mP[0], mP[1], mP[2]);

  // Sub-tet pieces Q^a_i = P ∩ S^a_i (and Q^b_j): volume v and first moment m = int x dV.
  // S^a_i is the cone from the centroid c_a of A over face i, and P lies strictly inside A, so
  // the boundary of Q^a_i is (∂P ∩ S^a_i) plus pieces of the three partition planes of S^a_i,
  // which pass through c_a. Cut into cones with apex c_a, those pieces have zero volume: v and m
  // follow from the faces of P split among the S^a_i, each piece added as a cone from c_a.
  detail::SubTetSplitter sa, sb;
  sa.init(ba.G, ba.c, apex_a.data());
  sb.init(bb.G, bb.c, apex_b.data());
  {
    detail::Polygon face, h0, h1;
    const bool ok = detail::for_each_face(P, [&](const int* idx, int nf) {
      if (nf > detail::Polygon::kMaxVerts) return false;
      face.n = nf;
      for (int q = 0; q < nf; ++q)
        for (int d = 0; d < 3; ++d) face.x[q][d] = P.x[idx[q]][d];
      sa.run(face, h0, h1);
      sb.run(face, h0, h1);
      return sa.ok && sb.ok;
    });
    if (!ok) {
      res.degenerate = true;
      return res;
    }
  }
  Eigen::Vector4d va, vb;
  Eigen::Matrix<double, 3, 4> ma, mb;
  for (int i = 0; i < 4; ++i) {
    va(i) = sa.v6[i] / 6.0;
    vb(i) = sb.v6[i] / 6.0;
    ma.col(i) = Vector3d(sa.m24[i][0], sa.m24[i][1], sa.m24[i][2]) / 24.0;
    mb.col(i) = Vector3d(sb.m24[i][0], sb.m24[i][1], sb.m24[i][2]) / 24.0;
  }
  // The cones from a distant apex cancel heavily when P is thin (absolute error ~ eps_mach |face|
  // h). Take the largest piece of each side as P minus the others, P's moments being accurate
  // (reference point inside P): the pieces then carry relative errors ~ eps_mach h / depth.
  for (int side = 0; side < 2; ++side) {
    Eigen::Vector4d& v = side == 0 ? va : vb;
    Eigen::Matrix<double, 3, 4>& mm = side == 0 ? ma : mb;
    Eigen::Index imax = 0;
    v.maxCoeff(&imax);
    v(imax) = 0.0;
    mm.col(imax).setZero();
    v(imax) = vol - v.sum();
    mm.col(imax) = momP - mm.rowwise().sum();
  }

  // L_xy(i, k) = int over piece i of tet x of lambda^y_k  (lambda affine: G m + c v).
  const Eigen::Matrix4d Laa = ma.transpose() * ba.G.transpose() + va * ba.c.transpose();
  const Eigen::Matrix4d Lab = ma.transpose() * bb.G.transpose() + va * bb.c.transpose();
  const Eigen::Matrix4d Lba = mb.transpose() * ba.G.transpose() + vb * ba.c.transpose();
  const Eigen::Matrix4d Lbb = mb.transpose() * bb.G.transpose() + vb * bb.c.transpose();

  // Integrals of the potentials (per unit eps_p): Phi = int_P phi = sum_i 4 int_{Q_i} lambda_i.
  const double phi_a = 4.0 * Laa.trace();
  const double phi_b = 4.0 * Lbb.trace();

  // Nodal forces, docs/contact-potential.md Eq. (C9):
  //   f^a_k = eps [ sum_i 4 grad(l^a_i) L_aa(i,k) - sum_j 4 grad(l^b_j) L_ba(j,k) - Phi_b grad(l^a_k) ]
  //   f^b_k = eps [ sum_j 4 grad(l^b_j) L_bb(j,k) - sum_i 4 grad(l^a_i) L_ab(i,k) - Phi_a grad(l^b_k) ]
  // MunjizaSurface adds eps Phi_a grad(l^a_k) to f^a_k and eps Phi_b grad(l^b_k) to f^b_k.
  const Eigen::Matrix<double, 3, 4> GaT = ba.G.transpose(), GbT = bb.G.transpose();
  const double ca_corr = dist == NodalDistribution::MunjizaSurface ? phi_a - phi_b : -phi_b;
  const double cb_corr = dist == NodalDistribution::MunjizaSurface ? phi_b - phi_a : -phi_a;
  res.f_a = eps_p * (4.0 * (GaT * Laa - GbT * Lba) + ca_corr * GaT);
  res.f_b = eps_p * (4.0 * (GbT * Lbb - GaT * Lab) + cb_corr * GbT);

  res.energy_a = eps_p * phi_a;
  res.energy_b = eps_p * phi_b;
  res.energy = res.energy_a + res.energy_b;
  res.overlap_volume = vol;
  res.contact_point = o + momP / vol;

  // Resultant on b, eps_p int_P (grad phi_b - grad phi_a), from the piece volumes.
  const Vector3d F = 4.0 * (GbT * vb - GaT * va);
  double scale = 0.0;
  for (int i = 0; i < 4; ++i) scale += 4.0 * (GaT.col(i).norm() * std::abs(va(i)) + GbT.col(i).norm() * std::abs(vb(i)));
  res.force_b = eps_p * F;
  res.normal_force = res.force_b.norm();
  if (F.norm() > 1e-12 * scale) res.normal = F.normalized();
  res.in_contact = true;
  return res;
}

/// Contact of a linear tet with a rigid plane. Allowed half-space: (x - point) . normal >= 0;
/// normal is normalised here. Penetration depth d(x) = (point - x) . normal on the forbidden side
/// H. Energy U = k_plane int_{A∩H} d dV ("hydrostatic" penalty: pressure k_plane d on the
/// penetrating faces of the tet, distributed by its shape functions); f = -dU/dx exactly:
///   f_k = k_plane [ normal int_{A∩H} N_k dV - grad N_k int_{A∩H} d dV ],
/// resultant k_plane |A∩H| normal. k_plane [Pa/m]; 4 eps_p (1/h_tet + 1/h_other) matches the
/// face-to-face stiffness of tet_tet_contact (docs/contact-potential.md).
inline PlaneContactResult tet_plane_contact(const Mat34& x, const Eigen::Vector3d& point,
                                            const Eigen::Vector3d& normal, double k_plane) {
  using Eigen::Vector3d;
  using Eigen::Vector4d;
  PlaneContactResult res;
  const double nn = normal.norm();
  if (!(nn > 0.0)) {
    res.degenerate = true;
    return res;
  }
  const Vector3d n = normal / nn;
  // Plane moved by the rounding of the input into the forbidden side: exact touching gives zero.
  const double dtol = 32.0 * std::numeric_limits<double>::epsilon() *
                      (point.cwiseAbs().maxCoeff() + x.cwiseAbs().maxCoeff());
  Vector4d depth;
  for (int k = 0; k < 4; ++k) depth(k) = (point - x.col(k)).dot(n) - dtol;
  if (!(depth.maxCoeff() > 0.0)) return res;

  const Vector3d o = 0.25 * x.rowwise().sum();
  const Mat34 X = x.colwise() - o;
  const detail::Bary b(X);
  if (!b.ok) {
    res.degenerate = true;
    return res;
  }
  const double d0 = (point - o).dot(n) - dtol;  // depth (shifted by dtol) = d0 - n . x, local x
  detail::Polyhedron P;
  P.set_tet(X, b.det > 0.0);
  const double n0 = n(0), n1 = n(1), n2 = n(2);
  if (!detail::clip(P, [=](const double* y) { return d0 - n0 * y[0] - n1 * y[1] - n2 * y[2]; })) {
    res.degenerate = true;
    return res;
  }
  double mq[3];
  const double vol = detail::moments(P, mq);
  if (!(vol > 0.0)) return res;
  const Vector3d mom(mq[0], mq[1], mq[2]);
  const double int_d = d0 * vol - n.dot(mom);  // int depth dV
  const Vector4d int_l = b.G * mom + b.c * vol;  // int N_k dV
  for (int k = 0; k < 4; ++k) res.f.col(k) = k_plane * (n * int_l(k) - b.G.row(k).transpose() * int_d);
  res.energy = k_plane * int_d;
  res.penetration_volume = vol;
  res.force = k_plane * vol * n;
  res.normal_force = k_plane * vol;
  res.normal = n;
  res.contact_point = o + mom / vol;
  res.in_contact = true;
  return res;
}

}  // namespace contact
}  // namespace fdem
