// fdem::membrane::ParticleContact — contact between the membrane triangles and the particles'
// surface (paper Sect. 4.2: the membrane confines the sample; "in-plane force only"). A force
// term (core/term.hpp). Formulation, guarantees and measured numbers: docs/membrane.md
// ("Membrane-particle contact").
//
// Formulation: a penalty on the distance between surface primitives, with a skin.
//   The membrane is its mid-surface; the rubber's faces are t0/2 away. Contact acts while a
//   vertex-triangle or edge-edge distance d is below the skin d^ (by default t0/2: the particle
//   touches the rubber's inner face). Every couple c of primitives stores
//       U_c = 1/2 K A_c m_c (d^ - d_c)^2   for d_c < d^, else 0,
//   K the penalty [Pa/m] (pressure per metre of closing of the skin), A_c the couple's area, m_c
//   the parallel-edge mollifier (1 except for nearly parallel edges). Couples:
//     node-on-membrane     particle surface node p  x membrane triangle T   A_c = A_p (p's share of the particle surface)
//     membrane-on-particle membrane node m          x particle triangle F   A_c = A_m (m's share of the membrane)
//     edge-edge            particle feature edge e  x membrane edge f       A_c = A_f (f's share of the membrane)
//   d is the exact distance between the two closed primitives (point-triangle, segment-segment).
//   The squared distance between a point and a non-degenerate triangle, or two non-parallel
//   segments, is the minimum of a strictly convex quadratic over a fixed simplex, so it is C^1 in
//   all node positions with gradient given by the minimiser (Danskin's theorem):
//     d(d)/d(node k of side 1) = alpha_k n,  d(d)/d(node k of side 2) = -beta_k n,
//   alpha, beta the weights of the closest points x1 = sum alpha_k y_k, x2 = sum beta_k z_k,
//   n = (x1 - x2)/d. U is therefore C^1 and its forces f = -dU/dx are exact gradients
//   (conservative: the work of any closed path is zero; tested by central differences), the
//   normal forces K A m (d^ - d) alpha_k n and -... beta_k n are equal and opposite and act along
//   the line x1 - x2 (no moment: linear and angular momentum are conserved to round-off).
//   Near-parallel edges: the segment distance is not differentiable at parallel edges, so the
//   edge-edge energy is multiplied by m(x) = (x/eps)(2 - x/eps) for x = |e x f|^2 < eps =
//   kParallelMollifier |e0|^2 |f0|^2 (reference lengths), 1 above: C^1 with m = 0 at parallel
//   (the mollifier of Li et al. 2020, "Incremental Potential Contact", ACM TOG 39(4), Sect. 4.3,
//   with their eps factor 1e-3). Its forces are opposite pairs on each edge (no resultant) whose
//   moments cancel (x is rotation invariant).
//   Duplicates are kept, not removed: a point above a shared edge feels both triangles, above a
//   vertex all of its triangles (a sum of C^1 terms stays C^1; the stiffness varies by up to the
//   valence of the closest vertex, measured in the tests).
//
// What is guaranteed (docs/membrane.md): two triangle meshes that do not intersect can only
//   start to intersect when a vertex meets a triangle or an edge meets an edge (the collision
//   events of continuous collision detection: Provot 1997, Bridson, Fedkiw & Anderson 2002).
//   Every such event is a couple here at distance 0, where the penalty pushes with K A d^ per
//   couple and has stored 1/2 K A d^2: as long as every couple keeps d > 0, no particle node,
//   edge or face passes through the membrane and no membrane node or edge through a particle.
//   Not couples: particle edges whose neighbouring faces are coplanar within feature_angle (an
//   event there is a vertex-triangle event of the same faces), and edge pairs within the
//   mollifier's angle of parallel (an event there is a vertex-edge event, caught by the vertex-
//   triangle couples of the triangles that share the edge). stats().min_distance reports the
//   smallest distance of the couples in contact, stats().crossed the couples seen from the wrong
//   side (a particle node outside the membrane's outward normal, a membrane node inside a
//   particle face, face regions only): 0 unless the load exceeded what the skin holds.
//
// Friction: Coulomb, contact/friction.hpp per couple (spring k_t = kt_ratio K A_c, normal force
//   N = K A_c m_c (d^ - d), normal n, the relative displacement of the step at the couple's
//   closest points). The friction force F acts at x1 on side 1 (+alpha_k F) and at x2 on side 2
//   (-beta_k F); x1 - x2 = r = d n makes a moment r x F, which the zero-resultant field
//   g_i = lambda x rho_i, lambda = J^+ (-r x F) (J^+: J's inverse on its well-determined
//   directions, kCompensationCut), cancels over the couple's "compensating" nodes
//   (the triangle of a vertex-triangle couple, the 4 nodes of an edge-edge couple; rho_i from
//   their centroid, J = sum (|rho|^2 I - rho rho^T)): the force system is statically that of F at
//   x1 on both bodies, so angular momentum is conserved too. Its power F.(v1 - v2 - w x r), w =
//   J^+ sum rho_i x v_i the nodes' mean angular velocity, is exactly the friction step's, so du
//   includes -dt w x r and the dissipation of friction.hpp stays exact.
//
// Search: the membrane primitives' boxes, inflated by (d^ + buffer)/2, are binned in a uniform
//   grid (sorted cell keys; cell = the largest inflated membrane triangle); every particle
//   primitive looks up the cells of its own inflated box. A couple is listed iff the two boxes
//   overlap, i.e. the real boxes are closer than d^ + buffer on every axis, and is kept iff its
//   primitives are closer than d^ + buffer: the list holds every couple within d^ until some
//   node moved more than buffer/2 (no distance shrinks by more than buffer), when it is rebuilt. Friction
//   springs are carried over by key (node ids), released ones booked as friction dissipation.
//   Linear in the primitives (plus a sort of the cell keys); serial (rare).
//
// Particle surface: triangles (node triples, outward orientation for the crossed diagnostic
//   only), the exterior faces and later the fracture faces; set_particle_surface() replaces it.
//   Broken layouts (every tet owns its nodes) give a triangle soup: feature edges are found on
//   the reference positions (nodes within 1e-9 of the surface's size are one vertex), so a flat
//   hull facet's inner edges are not features in any layout. A change at x where couples are in contact changes U (new
//   faces, changed node areas): U_new(x) - U_old(x) is booked as surface_work() and into
//   energy().work, so the energy balance still closes.
//
// Time step: omega2_bound is Gershgorin's row sum of the couples' stiffness K A_c |w_n| sum|w|
//   (sum of the weights |w| = 2, normal and tangential springs max(1, kt_ratio) K A_c) for the
//   worst local case, a particle vertex on a membrane node with every duplicate at full weight:
//     membrane node m:  S_m = A_m V_p + V_m max(A_v, A_m) + V_m E_p A_e(m)
//     particle node p:  S_p = A_p V_M + T_p A_M + E(p) V_M A_E
//   (V_p, E_p, A_v: the most triangles, feature edges and node area at one particle vertex;
//   V_m the triangles at m, A_e(m) its largest edge area; V_M, A_M, A_E the membrane's largest;
//   T_p, E(p) the triangles and feature edges at p), omega^2 <= max_n 2 max(1, kt_ratio) K S_n/m_n.
//   It assumes edges longer than the skin (a point reaches one vertex's primitives at a time) and
//   leaves out the geometric terms K (d^ - d) d^2(d)/dx^2 (<= (d^ - d)/d of K). For a membrane
//   node m_n = rho t0 A_n: omega^2 ~ 2 K S/(rho t0 A_m), independent of the mesh size.
// Units SI. Threads: the narrow phase is an OpenMP loop over couples writing their own slots;
//   the couples in contact add their slots to their nodes in slot order (core::NodeForceScatter)
//   and energies are summed serially in couple order: bitwise the same for any thread count. Errors: std::invalid_argument at set-up
//   (parameters, node ids, shared nodes); compute() throws std::runtime_error only for a
//   membrane node at a non-finite position (degenerate couples are counted in
//   stats().degenerate and exert no force).
#pragma once
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "fdem/contact/friction.hpp"
#include "fdem/core/node_force_scatter.hpp"
#include "fdem/core/term.hpp"
#include "fdem/membrane/law.hpp"
#include "fdem/parallel/communicator.hpp"

namespace fdem::membrane {

using Vec3 = Eigen::Vector3d;

/// Parameters of the contact. Every value starts "not set" (NaN); the Python side declares the
/// defaults (fdem.physics.membrane.MEMBRANE, "contact").
struct ContactParams {
  double penalty = kUnset;        ///< K [Pa/m]: contact pressure per metre of closing of the skin
  double skin = kUnset;           ///< d^ [m]: contact acts at distances below it (> 0)
  double buffer = kUnset;         ///< search buffer [m] (> 0): re-search after a node moved buffer/2
  double friction = kUnset;       ///< Coulomb coefficient mu [-] (>= 0)
  double kt_ratio = kUnset;       ///< tangential spring of a couple / K A_c [-] (> 0)
  double feature_angle = kUnset;  ///< [rad] particle edges whose faces turn less are no edge-edge primitive, in [0, pi)

  void validate() const {
    auto need = [](bool ok, const char* name, double v, const char* why) {
      if (!ok) throw std::invalid_argument(std::string("fdem::membrane::ContactParams: ") + name + " = " + detail::num(v) + " " + why);
    };
    need(std::isfinite(penalty) && penalty > 0.0, "penalty", penalty, "(K, Pa/m) must be positive and finite");
    need(std::isfinite(skin) && skin > 0.0, "skin", skin, "(m) must be positive and finite");
    need(std::isfinite(buffer) && buffer > 0.0, "buffer", buffer, "(m) must be positive and finite");
    need(std::isfinite(friction) && friction >= 0.0, "friction", friction, "must be >= 0 and finite");
    need(std::isfinite(kt_ratio) && kt_ratio > 0.0, "kt_ratio", kt_ratio, "must be positive and finite");
    need(std::isfinite(feature_angle) && feature_angle >= 0.0 && feature_angle < M_PI, "feature_angle", feature_angle, "(rad) must lie in [0, pi)");
  }
};

/// Kinds of couples.
enum class CoupleKind : std::uint8_t {
  NodeOnMembrane = 0,      ///< particle surface node x membrane triangle
  MembraneOnParticle = 1,  ///< membrane node x particle surface triangle
  EdgeEdge = 2,            ///< particle feature edge x membrane edge
};

// --- Geometry of the closest points (pure functions; exposed for the tests) -------------------

/// Barycentric weights w of the point of triangle (a, b, c) closest to p (w >= 0, sum 1), by the
/// Voronoi regions of the vertices, edges and face (the region tests of Ericson 2005, Real-Time
/// Collision Detection, Sect. 5.1.5). A degenerate triangle (zero area) takes the closest of its
/// three edges. Returns the region: 0 face, 1..3 edge (bc, ca, ab: opposite vertex 0..2), 4..6 vertex a, b, c.
inline int closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, double w[3]) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) { w[0] = 1.0; w[1] = w[2] = 0.0; return 4; }
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) { w[1] = 1.0; w[0] = w[2] = 0.0; return 5; }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    w[0] = 1.0 - v; w[1] = v; w[2] = 0.0;
    return 3;
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) { w[2] = 1.0; w[0] = w[1] = 0.0; return 6; }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double v = d2 / (d2 - d6);
    w[0] = 1.0 - v; w[1] = 0.0; w[2] = v;
    return 2;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double v = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    w[0] = 0.0; w[1] = 1.0 - v; w[2] = v;
    return 1;
  }
  const double den = va + vb + vc;  // = |ab x ac|^2
  if (!(den > 1e-300) || !(den > 1e-24 * ab.squaredNorm() * ac.squaredNorm())) {
    // degenerate: the closest of the three edges (each a clamped projection)
    double best = std::numeric_limits<double>::infinity();
    const Vec3* V[3] = {&a, &b, &c};
    for (int e = 0; e < 3; ++e) {
      const Vec3 &u = *V[(e + 1) % 3], &v = *V[(e + 2) % 3];
      const Vec3 uv = v - u;
      const double L = uv.squaredNorm();
      const double s = L > 0.0 ? std::clamp((p - u).dot(uv) / L, 0.0, 1.0) : 0.0;
      const double dd = (p - (u + s * uv)).squaredNorm();
      if (dd < best) {
        best = dd;
        w[e] = 0.0;
        w[(e + 1) % 3] = 1.0 - s;
        w[(e + 2) % 3] = s;
      }
    }
    return 1;
  }
  const double v = vb / den, u = vc / den;
  w[0] = 1.0 - v - u; w[1] = v; w[2] = u;
  return 0;
}

/// Parameters s, t in [0, 1] of the closest points P + s (Q - P) and A + t (B - A) of two
/// segments: the minimiser of the convex quadratic over the unit square, by projecting on one
/// line, clamping, and re-projecting on the other (as in Ericson 2005, Sect. 5.1.9). Parallel
/// segments (not unique) get s from the clamped projection of the other's start.
inline void closest_on_segments(const Vec3& P, const Vec3& Q, const Vec3& A, const Vec3& B, double& s, double& t) {
  const Vec3 d1 = Q - P, d2 = B - A, r = P - A;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  const double tiny = 1e-300;
  if (a <= tiny && e <= tiny) { s = t = 0.0; return; }
  if (a <= tiny) { s = 0.0; t = std::clamp(f / e, 0.0, 1.0); return; }
  const double c = d1.dot(r);
  if (e <= tiny) { t = 0.0; s = std::clamp(-c / a, 0.0, 1.0); return; }
  const double b = d1.dot(d2), den = a * e - b * b;
  s = den > 0.0 ? std::clamp((b * f - c * e) / den, 0.0, 1.0) : 0.0;
  t = (b * s + f) / e;
  if (t < 0.0) {
    t = 0.0;
    s = std::clamp(-c / a, 0.0, 1.0);
  } else if (t > 1.0) {
    t = 1.0;
    s = std::clamp((b - c) / a, 0.0, 1.0);
  }
}

/// The parallel-edge mollifier m(x) = (x/eps)(2 - x/eps) for x < eps, else 1, and dm/dx.
inline double parallel_mollifier(double x, double eps, double& dm) {
  if (x >= eps) { dm = 0.0; return 1.0; }
  const double y = x / eps;
  dm = (2.0 - 2.0 * y) / eps;
  return y * (2.0 - y);
}

/// Search and contact statistics.
struct ContactStats {
  std::size_t couples[3] = {0, 0, 0};   ///< candidate couples now, per CoupleKind
  std::size_t touching[3] = {0, 0, 0};  ///< couples in contact at the last compute, per kind
  std::size_t searches = 0;             ///< candidate searches since set-up
  std::size_t computes = 0;             ///< computes since set-up
  std::size_t evaluated = 0;            ///< couples whose closest points were computed, cumulative (the rest were bounded apart)
  std::size_t degenerate = 0;           ///< couples at zero distance or with a degenerate primitive, cumulative
  std::size_t crossed = 0;              ///< couples in contact seen from the wrong side at the last compute
  std::size_t surface_changes = 0;      ///< set_particle_surface() calls taken into account
  double min_distance = std::numeric_limits<double>::infinity();  ///< smallest distance of a couple in contact at the last compute [m]
  std::size_t particle_nodes = 0, particle_triangles = 0, feature_edges = 0;
  std::size_t membrane_nodes = 0, membrane_triangles = 0, membrane_edges = 0;
};

class ParticleContact : public core::ForceTerm {
 public:
  /// The parallel-edge mollifier threshold factor of Li et al. 2020 (Sect. 4.3).
  static constexpr double kParallelMollifier = 1e-3;
  /// Friction's moment compensation: eigenvalues of J below this x its largest are dropped (pseudo-inverse).
  static constexpr double kCompensationCut = 1e-6;

  /// The membrane: triangles mtri [n_mtri][3] (outward: (x1 - x0) x (x2 - x0) points away from
  /// the sample) into a layout of n_nodes nodes with reference positions X [n_nodes][3].
  void setup(const std::int32_t* mtri, std::ptrdiff_t n_mtri, const double* X, std::ptrdiff_t n_nodes, const ContactParams& p) {
    p.validate();
    if (n_mtri < 1) throw std::invalid_argument("membrane contact: the membrane has no triangles");
    params_ = p;
    n_nodes_ = n_nodes;
    X_.assign(X, X + 3 * n_nodes);
    check_triangles(mtri, n_mtri, "membrane");
    mtri_.assign(mtri, mtri + 3 * n_mtri);
    area_.assign(static_cast<std::size_t>(n_nodes), 0.0);
    is_membrane_.assign(static_cast<std::size_t>(n_nodes), 0);
    // nodes, node areas, unique edges and their areas (A/3 of each adjacent triangle)
    std::vector<std::array<std::int32_t, 2>> e;
    for (std::ptrdiff_t t = 0; t < n_mtri; ++t) {
      const std::int32_t* v = &mtri_[static_cast<std::size_t>(3 * t)];
      const double A = tri_area(X_.data(), v);
      for (int k = 0; k < 3; ++k) {
        area_[static_cast<std::size_t>(v[k])] += A / 3.0;
        is_membrane_[static_cast<std::size_t>(v[k])] = 1;
        e.push_back({std::min(v[k], v[(k + 1) % 3]), std::max(v[k], v[(k + 1) % 3])});
      }
    }
    mnode_.clear();
    for (std::ptrdiff_t n = 0; n < n_nodes; ++n)
      if (is_membrane_[static_cast<std::size_t>(n)]) mnode_.push_back(static_cast<std::int32_t>(n));
    std::vector<std::array<std::int32_t, 2>> u = e;
    std::sort(u.begin(), u.end());
    u.erase(std::unique(u.begin(), u.end()), u.end());
    medge_.clear();
    for (const auto& q : u) medge_.insert(medge_.end(), {q[0], q[1]});
    medge_area_.assign(u.size(), 0.0);
    for (std::ptrdiff_t t = 0; t < n_mtri; ++t) {
      const std::int32_t* v = &mtri_[static_cast<std::size_t>(3 * t)];
      const double A = tri_area(X_.data(), v);
      for (int k = 0; k < 3; ++k) {
        const std::array<std::int32_t, 2> q{std::min(v[k], v[(k + 1) % 3]), std::max(v[k], v[(k + 1) % 3])};
        medge_area_[static_cast<std::size_t>(std::lower_bound(u.begin(), u.end(), q) - u.begin())] += A / 3.0;
      }
    }
    ptri_.clear();
    pnode_.clear();
    pedge_.clear();
    surf_ = pending_ = Surface{};
    has_pending_ = false;
    // per membrane node: triangles at it and the largest area of its edges (time-step bound)
    {
      std::vector<std::int32_t> local(static_cast<std::size_t>(n_nodes), -1);
      for (std::size_t k = 0; k < mnode_.size(); ++k) local[static_cast<std::size_t>(mnode_[k])] = static_cast<std::int32_t>(k);
      mvalence_.assign(mnode_.size(), 0);
      medge_area_max_.assign(mnode_.size(), 0.0);
      for (std::int32_t v : mtri_) ++mvalence_[static_cast<std::size_t>(local[static_cast<std::size_t>(v)])];
      for (std::size_t f = 0; f < medge_area_.size(); ++f)
        for (int k = 0; k < 2; ++k) {
          double& m = medge_area_max_[static_cast<std::size_t>(local[static_cast<std::size_t>(medge_[2 * f + k])])];
          m = std::max(m, medge_area_[f]);
        }
    }
    built_ = false;
    dirty_ = true;
    couples_.clear();
    q_d0_.clear();
    fric_.clear();
    slot_node_.clear();
    slot_force_.clear();
    build_dense();
    e_penalty_ = e_spring_ = e_friction_ = surface_work_ = 0.0;
    stats_ = ContactStats{};
    stats_.membrane_nodes = mnode_.size();
    stats_.membrane_triangles = static_cast<std::size_t>(n_mtri);
    stats_.membrane_edges = u.size();
  }

  /// MPI ranks (docs/parallel.md): every rank has the whole membrane and the surface of its own
  /// particles (set_particle_surface); the contact forces on the membrane nodes are then summed
  /// exactly over the ranks at every step, so that every rank moves the membrane alike.
  /// compute() is collective from then on.
  void set_partition(const parallel::Communicator& c) {
    if (c.serial()) return;
    comm_ = c;
    distributed_ = true;
    build_dense();
  }

  /// Replaces the particle surface by the triangles tri [n_tri][3] (outward; exterior faces and
  /// fracture faces). Validated now, taken into account at the next compute() (see the header
  /// for the energy of the change).
  void set_particle_surface(const std::int32_t* tri, std::ptrdiff_t n_tri) {
    if (n_tri < 0) throw std::invalid_argument("membrane contact: negative triangle count");
    check_triangles(tri, n_tri, "particle surface");
    for (std::ptrdiff_t k = 0; k < 3 * n_tri; ++k)
      if (is_membrane_[static_cast<std::size_t>(tri[k])])
        throw std::invalid_argument("membrane contact: particle surface triangle " + std::to_string(k / 3) + " uses membrane node " + std::to_string(tri[k]));
    pending_ = build_surface(tri, n_tri);
    has_pending_ = true;
  }

  /// Migration (docs/parallel.md, "Migration"): this rank's couples (keys, friction springs,
  /// k_t) as bytes for migrate() on the ranks.
  std::vector<std::uint8_t> couple_records() const {
    core::Archive a;
    a.put(keys_);
    contact::save_states(a, fric_);
    std::vector<double> kt(couples_.size());
    for (std::size_t q = 0; q < kt.size(); ++q) kt[q] = couples_[q].kt;
    a.put(kt);
    return std::move(a.bytes);
  }
  /// After a migration: this rank's particles' surface is now tri [n_tri][3], installed at once
  /// (the ranks' surfaces together are the same surface as before: no work is booked), and its
  /// couples are those of every rank's couple_records (rank order) whose particle node is own
  /// (own[node] != 0). The next compute searches and carries their springs over by key.
  void migrate(const std::vector<std::vector<std::uint8_t>>& parts, const std::uint8_t* own, const std::int32_t* tri, std::ptrdiff_t n_tri) {
    set_particle_surface(tri, n_tri);
    install_surface();
    --stats_.surface_changes;  // the same surface, split anew
    std::vector<std::pair<Key, std::pair<contact::FrictionState, double>>> all;
    for (const auto& bytes : parts) {
      core::Archive a(bytes);
      std::vector<Key> k;
      std::vector<contact::FrictionState> f;
      std::vector<double> kt;
      a.get(k);
      contact::load_states(a, f);
      a.get(kt);
      if (!a.done() || f.size() != k.size() || kt.size() != k.size()) throw std::invalid_argument("membrane contact: malformed couple records");
      for (std::size_t q = 0; q < k.size(); ++q) {
        const std::int32_t pn = k[q].v[0] == 1 ? k[q].v[2] : k[q].v[1];  // a particle node of the couple's key
        if (own[static_cast<std::size_t>(pn)]) all.push_back({k[q], {f[q], kt[q]}});
      }
    }
    std::stable_sort(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    all.erase(std::unique(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.first == b.first; }), all.end());
    keys_.clear();
    fric_.clear();
    couples_.clear();
    q_d0_.clear();  // the next compute searches (dirty_); a checkpoint before it has no bounds
    for (const auto& e : all) {
      keys_.push_back(e.first);
      fric_.push_back(e.second.first);
      couples_.push_back(Couple{CoupleKind::NodeOnMembrane, -1, -1, 0.0, e.second.second, 0.0});  // only k_t is read before the search
    }
    dirty_ = true;
  }

  // --- The force-term protocol --------------------------------------------------------------
  const char* name() const override { return "membrane_contact"; }
  std::ptrdiff_t term_nodes() const override { return n_nodes_; }

  void compute(const core::StepState& s) override {
    const double* x = s.x;
    if (has_pending_) {
      // the first surface is the initial state; a later change at x is booked
      const bool change = built_ && stats_.surface_changes > 0;
      double u_old = 0.0;
      if (change) {
        if (needs_rebuild(x)) rebuild(x);
        u_old = penalty_energy_at(x);
      }
      install_surface();
      rebuild(x);
      narrow_phase(x, s.v_half, s.dt);
      if (change) surface_work_ += e_penalty_ - u_old;
    } else {
      if (dirty_ || needs_rebuild(x)) rebuild(x);
      narrow_phase(x, s.v_half, s.dt);
    }
    ++stats_.computes;
  }

  core::GatherView forces() const override { return scatter_.view(); }
  core::TermEnergy energy() const override { return {surface_work_, e_penalty_ + e_spring_, 0.0, e_friction_}; }
  // Checkpoints (core/archive.hpp): the particle surface (installed and pending), the search
  // (couples, keys, positions at the search), friction springs, per-couple state and energies.
  void save(core::Archive& a) const override {
    a.tag("membrane_contact", n_nodes_);
    save_surface(a, surf_);
    save_surface(a, pending_);
    a.put(area_);
    a.put(ptri_);
    a.put(pnode_);
    a.put(pedge_);
    for (bool b : {has_pending_, built_, dirty_}) a.put(static_cast<std::uint8_t>(b));
    a.put(x_build_);
    a.put(watched_);
    a.put(couples_);
    a.put(q_d0_);  // the couples' distances at the search: a resumed run skips the couples an uninterrupted one does
    a.put(keys_);
    contact::save_states(a, fric_);
    a.put(slot_node_);
    a.put(slot_force_);
    for (const auto* v : {&q_energy_, &q_spring_, &q_diss_, &q_dist_}) a.put(*v);
    for (const auto* v : {&q_touch_, &q_dirty_, &q_bad_, &q_crossed_}) a.put(*v);
    for (double v : {e_penalty_, e_spring_, e_friction_, surface_work_}) a.put(v);
    a.put(stats_);
  }
  void load(core::Archive& a) override {
    a.expect("membrane_contact", n_nodes_);
    load_surface(a, surf_);
    load_surface(a, pending_);
    a.get(area_);
    a.get(ptri_);
    a.get(pnode_);
    a.get(pedge_);
    for (bool* b : {&has_pending_, &built_, &dirty_}) {
      std::uint8_t v = 0;
      a.get(v);
      *b = v != 0;
    }
    a.get(x_build_);
    a.get(watched_);
    a.get(couples_);
    a.get(q_d0_);
    if (!q_d0_.empty() && q_d0_.size() != couples_.size()) throw std::invalid_argument("membrane_contact: the checkpoint's couple distances do not match its couples");
    a.get(keys_);
    contact::load_states(a, fric_);
    a.get(slot_node_);
    a.get(slot_force_);
    for (auto* v : {&q_energy_, &q_spring_, &q_diss_, &q_dist_}) a.get(*v);
    for (auto* v : {&q_touch_, &q_dirty_, &q_bad_, &q_crossed_}) a.get(*v);
    for (double* v : {&e_penalty_, &e_spring_, &e_friction_, &surface_work_}) a.get(*v);
    a.get(stats_);
    build_dense();  // derived from the slots and the couples in contact
    scatter_forces();
  }

  void begin(const core::StepState&) override { surface_work_ = 0.0; }

  /// omega^2 <= max_n 2 max(1, kt_ratio) K S_n / m_n over the membrane nodes and the particle
  /// surface nodes (the surface installed, or pending), mass [n_nodes]. S_n is the sum of the
  /// couple areas A_c that can press on node n at once at full weight when a particle vertex
  /// meets a membrane node (the worst case, all duplicates), see the header.
  double omega2_bound(const double* mass) const override {
    const Surface& P = has_pending_ ? pending_ : surf_;
    const double k = 2.0 * std::max(1.0, params_.kt_ratio) * params_.penalty;
    std::int32_t vm_max = 0;
    double am_max = 0.0, ae_max = 0.0;
    for (std::size_t j = 0; j < mnode_.size(); ++j) {
      vm_max = std::max(vm_max, mvalence_[j]);
      am_max = std::max(am_max, area_[static_cast<std::size_t>(mnode_[j])]);
      ae_max = std::max(ae_max, medge_area_max_[j]);
    }
    double w2 = 0.0;
    for (std::size_t j = 0; j < mnode_.size(); ++j) {
      const double Am = area_[static_cast<std::size_t>(mnode_[j])];
      const double S = Am * P.vertex_tris_max + mvalence_[j] * std::max(P.vertex_area_max, Am) +
                       static_cast<double>(mvalence_[j]) * P.vertex_edges_max * medge_area_max_[j];
      w2 = std::max(w2, k * S / mass[mnode_[j]]);
    }
    for (std::size_t j = 0; j < P.nodes.size(); ++j) {
      const double S = P.node_area[j] * vm_max + P.node_tris[j] * am_max + static_cast<double>(P.node_edges[j]) * vm_max * ae_max;
      w2 = std::max(w2, k * S / mass[P.nodes[j]]);
    }
    return w2;
  }

  // --- Energies and state -------------------------------------------------------------------
  double penalty_energy() const { return e_penalty_; }        ///< sum of U_c at the last compute [J]
  double spring_energy() const { return e_spring_; }          ///< friction springs at the last compute [J]
  double friction_dissipation() const { return e_friction_; } ///< cumulative since set-up [J]
  /// Per couple at the last compute (diagnostics): its friction dissipation [J], its kind and its 4 node ids.
  const std::vector<double>& couple_dissipation() const { return q_diss_; }
  int couple_kind(std::size_t q) const { return static_cast<int>(couples_[q].kind); }
  const std::vector<std::int32_t>& couple_nodes() const { return slot_node_; }
  double surface_work() const { return surface_work_; }       ///< energy of particle-surface changes since begin() [J]
  const ContactStats& stats() const { return stats_; }
  const ContactParams& params() const { return params_; }
  /// A search at the next compute, whatever moved (benchmarks: the distance bounds of a fresh list).
  void request_search() { dirty_ = true; }
  std::size_t touching() const { return stats_.touching[0] + stats_.touching[1] + stats_.touching[2]; }

  /// Penalty energy of the current candidate couples at positions x, without touching any state
  /// (finite differences; the energy of a surface change). Complete only while no node moved
  /// more than buffer/2 since the last search.
  double penalty_energy_at(const double* x) const {
    double u = 0.0;
    for (std::size_t q = 0; q < couples_.size(); ++q) {
      Geometry g;
      if (geometry(x, q, g) && g.d < params_.skin) u += 0.5 * params_.penalty * couples_[q].area * g.m * (params_.skin - g.d) * (params_.skin - g.d);
    }
    return u;
  }

  /// Node area A_n of the contact (membrane nodes: their share of the membrane; particle nodes:
  /// of the installed particle surface) [m^2], size n_nodes.
  const std::vector<double>& node_area() const { return area_; }
  const std::vector<std::int32_t>& membrane_nodes() const { return mnode_; }
  const std::vector<std::int32_t>& membrane_edges() const { return medge_; }        ///< [edge][2]
  const std::vector<std::int32_t>& particle_nodes() const { return pnode_; }
  const std::vector<std::int32_t>& particle_triangles() const { return ptri_; }     ///< [tri][3]
  const std::vector<std::int32_t>& feature_edges() const { return pedge_; }         ///< [edge][2]

  struct Couple {
    CoupleKind kind;
    std::int32_t i, j;  ///< primitive of side 1 (particle node / membrane node / particle edge), side 2 (membrane tri / particle tri / membrane edge)
    double area;        ///< A_c [m^2]
    double kt;          ///< tangential spring [N/m]
    double eps;         ///< edge-edge: mollifier threshold [m^4]
  };
  const std::vector<Couple>& couples() const { return couples_; }
  /// The 4 nodes of couple q: side 1 first (1 node, or 2 for edge-edge), then side 2.
  const std::int32_t* couple_nodes(std::size_t q) const { return &slot_node_[4 * q]; }

 private:
  // A particle surface with what the contact and the time-step bound need of it.
  struct Surface {
    std::vector<std::int32_t> tri;         // [tri][3]
    std::vector<std::int32_t> nodes;       // its nodes, increasing
    std::vector<double> node_area;         // [node of `nodes`] A_p
    std::vector<std::int32_t> node_tris;   // [node] triangles containing it
    std::vector<std::int32_t> node_edges;  // [node] feature edges at it
    std::vector<std::int32_t> edges;       // feature edges [edge][2], increasing
    std::int32_t vertex_tris_max = 0;      // most triangles at one vertex (coincident nodes are one vertex)
    std::int32_t vertex_edges_max = 0;     // most feature edges at one vertex
    double vertex_area_max = 0.0;          // largest sum of A_p over the nodes of one vertex [m^2]
  };

  struct Key {
    std::int32_t v[5];
    friend bool operator<(const Key& a, const Key& b) {
      for (int k = 0; k < 5; ++k)
        if (a.v[k] != b.v[k]) return a.v[k] < b.v[k];
      return false;
    }
    friend bool operator==(const Key& a, const Key& b) {
      for (int k = 0; k < 5; ++k)
        if (a.v[k] != b.v[k]) return false;
      return true;
    }
  };
  struct Geometry {
    int n1 = 1;                   // nodes on side 1
    double alpha[2] = {1.0, 0.0}; // side-1 weights
    double beta[3] = {0.0, 0.0, 0.0};  // side-2 weights (3 for a triangle, 2 for an edge)
    Vec3 x1, x2, r;               // closest points, r = x1 - x2
    double d = 0.0;               // |r|
    double m = 1.0, dm = 0.0;     // mollifier and its derivative (edge-edge)
    double x = 0.0;               // |e x f|^2 (edge-edge)
    int region = 0;               // point-triangle region
  };

  ContactParams params_;
  std::ptrdiff_t n_nodes_ = 0;
  std::vector<double> X_;                 // [node][3] reference positions
  std::vector<std::int32_t> mtri_, medge_, mnode_;
  std::vector<double> medge_area_;
  std::vector<std::uint8_t> is_membrane_;
  std::vector<double> area_;              // [node] A_n
  std::vector<std::int32_t> ptri_, pnode_, pedge_;
  Surface surf_, pending_;
  std::vector<std::int32_t> mvalence_;     // [membrane node of mnode_] triangles at it
  std::vector<double> medge_area_max_;    // [membrane node of mnode_] largest area of its edges
  bool has_pending_ = false, built_ = false, dirty_ = true;
  std::vector<double> x_build_;           // [participating node][3] positions at the last search
  std::vector<double> q_d0_;              // [couple] its distance at the search (-inf: unknown); checkpointed (it decides the cost)
  double moved_ = 0.0;                    // largest node displacement since the search [m]
  std::vector<std::int32_t> watched_;     // participating nodes (membrane, then particle)
  std::vector<Couple> couples_;
  std::vector<Key> keys_;
  std::vector<contact::FrictionState> fric_;
  std::vector<std::int32_t> slot_node_;   // [couple][4]
  std::vector<double> slot_force_;        // [couple][4][3]
  core::NodeForceScatter scatter_;        // what the solver reads: the couples in contact, per node
  // per couple, per step
  std::vector<double> q_energy_, q_spring_, q_diss_, q_dist_;
  std::vector<std::uint8_t> q_touch_, q_dirty_, q_bad_, q_crossed_;
  double e_penalty_ = 0.0, e_spring_ = 0.0, e_friction_ = 0.0, surface_work_ = 0.0;
  ContactStats stats_;

  static void save_surface(core::Archive& a, const Surface& S) {
    a.put(S.tri);
    a.put(S.nodes);
    a.put(S.node_area);
    a.put(S.node_tris);
    a.put(S.node_edges);
    a.put(S.edges);
    a.put(S.vertex_tris_max);
    a.put(S.vertex_edges_max);
    a.put(S.vertex_area_max);
  }
  static void load_surface(core::Archive& a, Surface& S) {
    a.get(S.tri);
    a.get(S.nodes);
    a.get(S.node_area);
    a.get(S.node_tris);
    a.get(S.node_edges);
    a.get(S.edges);
    a.get(S.vertex_tris_max);
    a.get(S.vertex_edges_max);
    a.get(S.vertex_area_max);
  }
  static double tri_area(const double* X, const std::int32_t* v) {
    const Eigen::Map<const Vec3> a(X + 3 * v[0]), b(X + 3 * v[1]), c(X + 3 * v[2]);
    return 0.5 * (b - a).cross(c - a).norm();
  }
  static Vec3 pos(const double* x, std::int32_t n) { return Eigen::Map<const Vec3>(x + 3 * static_cast<std::size_t>(n)); }

  void check_triangles(const std::int32_t* t, std::ptrdiff_t n, const char* what) const {
    for (std::ptrdiff_t k = 0; k < n; ++k) {
      const std::int32_t* v = t + 3 * k;
      for (int j = 0; j < 3; ++j)
        if (v[j] < 0 || v[j] >= n_nodes_)
          throw std::invalid_argument(std::string("membrane contact: ") + what + " triangle " + std::to_string(k) + " refers to node " + std::to_string(v[j]) +
                                      " outside [0, " + std::to_string(n_nodes_) + ")");
      if (v[0] == v[1] || v[1] == v[2] || v[0] == v[2])
        throw std::invalid_argument(std::string("membrane contact: ") + what + " triangle " + std::to_string(k) + " repeats a node");
      if (!(tri_area(X_.data(), v) > 0.0))
        throw std::invalid_argument(std::string("membrane contact: ") + what + " triangle " + std::to_string(k) + " has zero reference area");
    }
  }

  // Nodes, areas, feature edges and vertex counts of the triangles tri [n][3].
  Surface build_surface(const std::int32_t* tri_in, std::ptrdiff_t n_tri) const {
    Surface S;
    S.tri.assign(tri_in, tri_in + 3 * n_tri);
    const std::size_t nt = static_cast<std::size_t>(n_tri);
    std::vector<double> a(static_cast<std::size_t>(n_nodes_), 0.0);
    std::vector<std::int32_t> cnt(static_cast<std::size_t>(n_nodes_), 0);
    for (std::size_t t = 0; t < nt; ++t) {
      const double A = tri_area(X_.data(), &S.tri[3 * t]);
      for (int k = 0; k < 3; ++k) {
        a[static_cast<std::size_t>(S.tri[3 * t + k])] += A / 3.0;
        ++cnt[static_cast<std::size_t>(S.tri[3 * t + k])];
      }
    }
    std::vector<std::int32_t> local(static_cast<std::size_t>(n_nodes_), -1);
    for (std::ptrdiff_t n = 0; n < n_nodes_; ++n)
      if (cnt[static_cast<std::size_t>(n)]) {
        local[static_cast<std::size_t>(n)] = static_cast<std::int32_t>(S.nodes.size());
        S.nodes.push_back(static_cast<std::int32_t>(n));
        S.node_area.push_back(a[static_cast<std::size_t>(n)]);
        S.node_tris.push_back(cnt[static_cast<std::size_t>(n)]);
      }
    // Vertices: nodes at the same reference position (within 1e-9 of the surface's size: the
    // copies of a broken layout differ by round-off) are one vertex. Sort by x, sweep, union.
    std::vector<std::int32_t> order(S.nodes);
    std::sort(order.begin(), order.end(), [&](std::int32_t p, std::int32_t q) { return X_[3 * p] < X_[3 * q] || (X_[3 * p] == X_[3 * q] && p < q); });
    double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
    double hi[3] = {-lo[0], -lo[1], -lo[2]};
    for (std::int32_t p : S.nodes)
      for (int i = 0; i < 3; ++i) {
        lo[i] = std::min(lo[i], X_[3 * p + i]);
        hi[i] = std::max(hi[i], X_[3 * p + i]);
      }
    double diag = 0.0;
    for (int i = 0; i < 3 && !S.nodes.empty(); ++i) diag += (hi[i] - lo[i]) * (hi[i] - lo[i]);
    const double tol = 1e-9 * std::sqrt(diag);
    std::vector<std::int32_t> root(order.size());
    for (std::size_t k = 0; k < root.size(); ++k) root[k] = static_cast<std::int32_t>(k);
    auto find = [&](std::int32_t k) {
      while (root[static_cast<std::size_t>(k)] != k) k = root[static_cast<std::size_t>(k)] = root[static_cast<std::size_t>(root[static_cast<std::size_t>(k)])];
      return k;
    };
    for (std::size_t k = 0; k < order.size(); ++k)
      for (std::size_t j = k + 1; j < order.size() && X_[3 * order[j]] - X_[3 * order[k]] <= tol; ++j) {
        const std::int32_t p = order[k], q = order[j];
        if (std::abs(X_[3 * p + 1] - X_[3 * q + 1]) <= tol && std::abs(X_[3 * p + 2] - X_[3 * q + 2]) <= tol) {
          const std::int32_t a = find(static_cast<std::int32_t>(k)), b = find(static_cast<std::int32_t>(j));
          root[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
        }
      }
    std::vector<std::int32_t> vertex(static_cast<std::size_t>(n_nodes_), -1), number(order.size(), -1);
    std::int32_t nv = -1;
    for (std::size_t k = 0; k < order.size(); ++k) {
      const std::int32_t r = find(static_cast<std::int32_t>(k));
      if (number[static_cast<std::size_t>(r)] < 0) number[static_cast<std::size_t>(r)] = ++nv;
      vertex[static_cast<std::size_t>(order[k])] = number[static_cast<std::size_t>(r)];
    }
    // Triangle edges by vertex pair, with the triangle's reference unit normal.
    struct E {
      std::int32_t va, vb, na, nb, tri;
    };
    std::vector<E> es;
    std::vector<Vec3> normal(nt);
    for (std::size_t t = 0; t < nt; ++t) {
      const std::int32_t* v = &S.tri[3 * t];
      normal[t] = (pos(X_.data(), v[1]) - pos(X_.data(), v[0])).cross(pos(X_.data(), v[2]) - pos(X_.data(), v[0])).normalized();
      for (int k = 0; k < 3; ++k) {
        std::int32_t p = v[k], q = v[(k + 1) % 3];
        if (p > q) std::swap(p, q);
        std::int32_t va = vertex[static_cast<std::size_t>(p)], vb = vertex[static_cast<std::size_t>(q)];
        if (va > vb) std::swap(va, vb);
        es.push_back({va, vb, p, q, static_cast<std::int32_t>(t)});
      }
    }
    std::sort(es.begin(), es.end(), [](const E& p, const E& q) {
      if (p.va != q.va) return p.va < q.va;
      if (p.vb != q.vb) return p.vb < q.vb;
      if (p.na != q.na) return p.na < q.na;
      if (p.nb != q.nb) return p.nb < q.nb;
      return p.tri < q.tri;
    });
    // An edge (node pair) is a feature edge if its vertex pair has one triangle only, or a
    // triangle that turns by feature_angle or more from one of the node pair's own triangles.
    const double cos_f = std::cos(params_.feature_angle);
    std::vector<std::array<std::int32_t, 2>> feat;
    for (std::size_t g0 = 0; g0 < es.size();) {
      std::size_t g1 = g0;
      while (g1 < es.size() && es[g1].va == es[g0].va && es[g1].vb == es[g0].vb) ++g1;
      for (std::size_t k = g0; k < g1;) {  // each node pair of the group once
        std::size_t k1 = k;
        while (k1 < g1 && es[k1].na == es[k].na && es[k1].nb == es[k].nb) ++k1;
        bool feature = g1 - g0 < 2;
        for (std::size_t i = k; i < k1 && !feature; ++i)
          for (std::size_t j = g0; j < g1 && !feature; ++j)
            if (j != i && normal[static_cast<std::size_t>(es[i].tri)].dot(normal[static_cast<std::size_t>(es[j].tri)]) < cos_f) feature = true;
        if (feature) feat.push_back({es[k].na, es[k].nb});
        k = k1;
      }
      g0 = g1;
    }
    std::sort(feat.begin(), feat.end());
    S.node_edges.assign(S.nodes.size(), 0);
    for (const auto& f : feat) {
      S.edges.insert(S.edges.end(), {f[0], f[1]});
      ++S.node_edges[static_cast<std::size_t>(local[static_cast<std::size_t>(f[0])])];
      ++S.node_edges[static_cast<std::size_t>(local[static_cast<std::size_t>(f[1])])];
    }
    // per vertex: triangles, feature edges and area of all its nodes
    std::vector<std::int32_t> vt(static_cast<std::size_t>(nv + 1), 0), ve(static_cast<std::size_t>(nv + 1), 0);
    std::vector<double> va(static_cast<std::size_t>(nv + 1), 0.0);
    for (std::size_t k = 0; k < S.nodes.size(); ++k) {
      const std::size_t v = static_cast<std::size_t>(vertex[static_cast<std::size_t>(S.nodes[k])]);
      vt[v] += S.node_tris[k];
      ve[v] += S.node_edges[k];
      va[v] += S.node_area[k];
    }
    for (std::size_t v = 0; v < vt.size(); ++v) {
      S.vertex_tris_max = std::max(S.vertex_tris_max, vt[v]);
      S.vertex_edges_max = std::max(S.vertex_edges_max, ve[v]);
      S.vertex_area_max = std::max(S.vertex_area_max, va[v]);
    }
    return S;
  }

  // The pending particle surface becomes the surface.
  void install_surface() {
    for (std::int32_t n : surf_.nodes) area_[static_cast<std::size_t>(n)] = 0.0;
    surf_ = std::move(pending_);
    pending_ = Surface{};
    has_pending_ = false;
    for (std::size_t k = 0; k < surf_.nodes.size(); ++k) area_[static_cast<std::size_t>(surf_.nodes[k])] = surf_.node_area[k];
    ptri_ = surf_.tri;
    pnode_ = surf_.nodes;
    pedge_ = surf_.edges;
    stats_.particle_nodes = pnode_.size();
    stats_.particle_triangles = ptri_.size() / 3;
    stats_.feature_edges = pedge_.size() / 2;
    ++stats_.surface_changes;
    dirty_ = true;
  }

  // True if some node moved more than buffer/2 since the last search; sets moved_ to the
  // largest displacement since then (the narrow phase's bound on how far a distance shrank).
  bool needs_rebuild(const double* x) {
    if (!built_) return true;
    double m2 = 0.0;
    for (std::size_t k = 0; k < watched_.size(); ++k) {
      const double* p = x + 3 * static_cast<std::size_t>(watched_[k]);
      const double* q = &x_build_[3 * k];
      m2 = std::max(m2, (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
    }
    moved_ = std::sqrt(m2);
    return m2 > 0.25 * params_.buffer * params_.buffer;
  }

  // --- Search ---------------------------------------------------------------------------------
  struct Box {
    double lo[3], hi[3];
  };
  Box box_of(const double* x, const std::int32_t* v, int n, double r) const {
    Box b;
    for (int i = 0; i < 3; ++i) {
      b.lo[i] = std::numeric_limits<double>::infinity();
      b.hi[i] = -std::numeric_limits<double>::infinity();
    }
    for (int k = 0; k < n; ++k)
      for (int i = 0; i < 3; ++i) {
        const double c = x[3 * static_cast<std::size_t>(v[k]) + i];
        b.lo[i] = std::min(b.lo[i], c - r);
        b.hi[i] = std::max(b.hi[i], c + r);
      }
    return b;
  }
  static bool overlap(const Box& a, const Box& b) {
    for (int i = 0; i < 3; ++i)
      if (a.hi[i] < b.lo[i] || b.hi[i] < a.lo[i]) return false;
    return true;
  }

  void rebuild(const double* x) {
    ++stats_.searches;
    const double r = 0.5 * (params_.skin + params_.buffer);
    // Membrane primitives: triangles (type 0), nodes (1), edges (2), their inflated boxes.
    const std::size_t nmt = mtri_.size() / 3, nmn = mnode_.size(), nme = medge_.size() / 2;
    std::vector<Box> mbox[3];
    mbox[0].resize(nmt);
    mbox[1].resize(nmn);
    mbox[2].resize(nme);
    double h = 0.0, lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
    for (std::size_t t = 0; t < nmt; ++t) {
      mbox[0][t] = box_of(x, &mtri_[3 * t], 3, r);
      for (int i = 0; i < 3; ++i) {
        h = std::max(h, mbox[0][t].hi[i] - mbox[0][t].lo[i]);
        lo[i] = std::min(lo[i], mbox[0][t].lo[i]);
      }
    }
    for (std::size_t k = 0; k < nmn; ++k) {
      mbox[1][k] = box_of(x, &mnode_[k], 1, r);
      for (int i = 0; i < 3; ++i)
        if (!std::isfinite(mbox[1][k].lo[i])) throw std::runtime_error("membrane contact: membrane node " + std::to_string(mnode_[k]) + " has a non-finite position");
    }
    for (std::size_t k = 0; k < nme; ++k) mbox[2][k] = box_of(x, &medge_[2 * k], 2, r);
    if (!(h > 0.0) || !std::isfinite(h)) throw std::runtime_error("membrane contact: the membrane's positions are not finite");
    // Cells: (i, j, k) packed in 21 bits each; a membrane primitive touches <= 2 cells per axis.
    constexpr std::int64_t kMaxCell = (std::int64_t(1) << 21) - 1;
    auto cell_of = [&](double c, int i) { return static_cast<std::int64_t>(std::floor((c - lo[i]) / h)); };
    auto key = [](std::int64_t i, std::int64_t j, std::int64_t k) { return (i << 42) | (j << 21) | k; };
    struct Entry {
      std::int64_t cell;
      std::int32_t id;
      bool operator<(const Entry& o) const { return cell < o.cell || (cell == o.cell && id < o.id); }
    };
    std::vector<Entry> grid[3];
    for (int type = 0; type < 3; ++type) {
      for (std::size_t id = 0; id < mbox[type].size(); ++id) {
        const Box& b = mbox[type][id];
        std::int64_t c0[3], c1[3];
        for (int i = 0; i < 3; ++i) {
          c0[i] = cell_of(b.lo[i], i);
          c1[i] = cell_of(b.hi[i], i);
          if (c0[i] < 0 || c1[i] > kMaxCell) throw std::runtime_error("membrane contact: the membrane spans more than 2^21 search cells (a node far away?)");
        }
        for (std::int64_t a = c0[0]; a <= c1[0]; ++a)
          for (std::int64_t bb = c0[1]; bb <= c1[1]; ++bb)
            for (std::int64_t c = c0[2]; c <= c1[2]; ++c) grid[type].push_back({key(a, bb, c), static_cast<std::int32_t>(id)});
      }
      std::sort(grid[type].begin(), grid[type].end());
    }
    // Queries: particle nodes -> membrane triangles, particle triangles -> membrane nodes,
    // feature edges -> membrane edges; each query's hits sorted and unique.
    std::vector<Couple> now;
    std::vector<std::int32_t> hits;
    auto query = [&](const Box& qb, int type) {
      hits.clear();
      std::int64_t c0[3], c1[3];
      for (int i = 0; i < 3; ++i) {
        if (!std::isfinite(qb.lo[i]) || !std::isfinite(qb.hi[i])) return;  // a non-finite particle node: no couple
        c0[i] = std::max<std::int64_t>(0, cell_of(qb.lo[i], i));
        c1[i] = std::min<std::int64_t>(kMaxCell, cell_of(qb.hi[i], i));
        if (c0[i] > c1[i]) return;
      }
      const std::vector<Entry>& g = grid[type];
      for (std::int64_t a = c0[0]; a <= c1[0]; ++a)
        for (std::int64_t b = c0[1]; b <= c1[1]; ++b)
          for (std::int64_t c = c0[2]; c <= c1[2]; ++c) {
            const std::int64_t k = key(a, b, c);
            auto it = std::lower_bound(g.begin(), g.end(), Entry{k, std::numeric_limits<std::int32_t>::min()});
            for (; it != g.end() && it->cell == k; ++it)
              if (overlap(qb, mbox[type][static_cast<std::size_t>(it->id)])) hits.push_back(it->id);
          }
      std::sort(hits.begin(), hits.end());
      hits.erase(std::unique(hits.begin(), hits.end()), hits.end());
    };
    const double K = params_.penalty, kt = params_.kt_ratio;
    for (std::size_t k = 0; k < pnode_.size(); ++k) {
      query(box_of(x, &pnode_[k], 1, r), 0);
      const double A = area_[static_cast<std::size_t>(pnode_[k])];
      for (std::int32_t t : hits) now.push_back({CoupleKind::NodeOnMembrane, static_cast<std::int32_t>(k), t, A, kt * K * A, 0.0});
    }
    for (std::size_t t = 0; 3 * t < ptri_.size(); ++t) {
      query(box_of(x, &ptri_[3 * t], 3, r), 1);
      for (std::int32_t m : hits) {
        const double A = area_[static_cast<std::size_t>(mnode_[static_cast<std::size_t>(m)])];
        now.push_back({CoupleKind::MembraneOnParticle, m, static_cast<std::int32_t>(t), A, kt * K * A, 0.0});
      }
    }
    for (std::size_t e = 0; 2 * e < pedge_.size(); ++e) {
      query(box_of(x, &pedge_[2 * e], 2, r), 2);
      const double le = (pos(X_.data(), pedge_[2 * e + 1]) - pos(X_.data(), pedge_[2 * e])).squaredNorm();
      for (std::int32_t f : hits) {
        const double A = medge_area_[static_cast<std::size_t>(f)];
        const double lf = (pos(X_.data(), medge_[2 * f + 1]) - pos(X_.data(), medge_[2 * f])).squaredNorm();
        now.push_back({CoupleKind::EdgeEdge, static_cast<std::int32_t>(e), f, A, kt * K * A, kParallelMollifier * le * lf});
      }
    }
    // Slot nodes of the new couples; only those closer than d^ + buffer are kept: until the
    // next search no node moves more than buffer/2, so no distance shrinks by more than buffer
    // and a couple left out now cannot touch before then (the boxes alone keep ~2-3x as many).
    std::vector<std::int32_t> nodes(4 * now.size());
    fill_nodes(now, nodes);
    {
      const double reach = params_.skin + params_.buffer;
      std::size_t kept = 0;
      q_d0_.assign(now.size(), -std::numeric_limits<double>::infinity());
      for (std::size_t q = 0; q < now.size(); ++q) {
        Geometry g;
        const bool ok = geometry(x, now[q], &nodes[4 * q], g);
        if (ok && !(g.d < reach)) continue;  // a degenerate couple is kept: counted where it is close
        if (ok) q_d0_[kept] = g.d;
        now[kept] = now[q];
        for (int k = 0; k < 4; ++k) nodes[4 * kept + k] = nodes[4 * q + k];
        ++kept;
      }
      now.resize(kept);
      nodes.resize(4 * kept);
      q_d0_.resize(kept);
      moved_ = 0.0;
    }
    // Keys of the kept couples; friction carried over by key.
    std::vector<Key> keys(now.size());
    for (std::size_t q = 0; q < now.size(); ++q) {
      const std::int32_t* v = &nodes[4 * q];
      const Couple& c = now[q];
      switch (c.kind) {
        case CoupleKind::NodeOnMembrane:
          keys[q] = {{0, v[0], c.j, 0, 0}};
          break;
        case CoupleKind::MembraneOnParticle: {
          std::int32_t t[3] = {v[1], v[2], v[3]};
          std::sort(t, t + 3);
          keys[q] = {{1, v[0], t[0], t[1], t[2]}};
          break;
        }
        case CoupleKind::EdgeEdge:
          keys[q] = {{2, v[0], v[1], c.j, 0}};
          break;
      }
    }
    std::vector<std::size_t> old_order(keys_.size());
    for (std::size_t k = 0; k < old_order.size(); ++k) old_order[k] = k;
    std::sort(old_order.begin(), old_order.end(), [&](std::size_t a, std::size_t b) { return keys_[a] < keys_[b]; });
    std::vector<contact::FrictionState> fric(now.size());
    std::vector<std::uint8_t> used(keys_.size(), 0);
    for (std::size_t q = 0; q < now.size(); ++q) {
      auto it = std::lower_bound(old_order.begin(), old_order.end(), keys[q], [&](std::size_t a, const Key& k) { return keys_[a] < k; });
      if (it == old_order.end() || !(keys_[*it] == keys[q])) continue;
      const std::size_t o = *it;
      used[o] = 1;
      fric[q] = fric_[o];
      // a changed node area changes k_t: keep the spring's energy (no work is done)
      if (couples_[o].kt != now[q].kt) fric[q].spring *= std::sqrt(couples_[o].kt / now[q].kt);
    }
    for (std::size_t o = 0; o < keys_.size(); ++o)
      if (!used[o] && fric_[o].spring.squaredNorm() > 0.0) e_friction_ += contact::release_friction(fric_[o], couples_[o].kt);
    couples_.swap(now);
    keys_.swap(keys);
    fric_.swap(fric);
    slot_node_.swap(nodes);
    const std::size_t nq = couples_.size();
    build_dense();
    slot_force_.assign(12 * nq, 0.0);
    q_energy_.assign(nq, 0.0);
    q_spring_.assign(nq, 0.0);
    q_diss_.assign(nq, 0.0);
    q_dist_.assign(nq, std::numeric_limits<double>::infinity());
    q_touch_.assign(nq, 0);
    q_bad_.assign(nq, 0);
    q_crossed_.assign(nq, 0);
    q_dirty_.assign(nq, 1);
    for (int k = 0; k < 3; ++k) stats_.couples[k] = 0;
    for (const Couple& c : couples_) ++stats_.couples[static_cast<int>(c.kind)];
    // positions of the participating nodes at this search
    watched_ = mnode_;
    watched_.insert(watched_.end(), pnode_.begin(), pnode_.end());
    x_build_.resize(3 * watched_.size());
    for (std::size_t k = 0; k < watched_.size(); ++k)
      for (int i = 0; i < 3; ++i) x_build_[3 * k + i] = x[3 * static_cast<std::size_t>(watched_[k]) + i];
    built_ = true;
    dirty_ = false;
  }

  // The 4 slot nodes of each couple: side 1 first (1 node, or 2 for edge-edge), then side 2.
  void fill_nodes(const std::vector<Couple>& cs, std::vector<std::int32_t>& nodes) const {
    for (std::size_t q = 0; q < cs.size(); ++q) {
      std::int32_t* v = &nodes[4 * q];
      const Couple& c = cs[q];
      switch (c.kind) {
        case CoupleKind::NodeOnMembrane:
          v[0] = pnode_[static_cast<std::size_t>(c.i)];
          for (int j = 0; j < 3; ++j) v[1 + j] = mtri_[3 * static_cast<std::size_t>(c.j) + j];
          break;
        case CoupleKind::MembraneOnParticle:
          v[0] = mnode_[static_cast<std::size_t>(c.i)];
          for (int j = 0; j < 3; ++j) v[1 + j] = ptri_[3 * static_cast<std::size_t>(c.j) + j];
          break;
        case CoupleKind::EdgeEdge:
          v[0] = pedge_[2 * static_cast<std::size_t>(c.i)];
          v[1] = pedge_[2 * static_cast<std::size_t>(c.i) + 1];
          v[2] = medge_[2 * static_cast<std::size_t>(c.j)];
          v[3] = medge_[2 * static_cast<std::size_t>(c.j) + 1];
          break;
      }
    }
  }

  // --- Narrow phase -----------------------------------------------------------------------------
  // Closest points of couple q at positions x; false if a primitive is degenerate there.
  bool geometry(const double* x, std::size_t q, Geometry& g) const { return geometry(x, couples_[q], &slot_node_[4 * q], g); }
  static bool geometry(const double* x, const Couple& c, const std::int32_t* v, Geometry& g) {
    const Vec3 y0 = pos(x, v[0]), y1 = pos(x, v[1]), y2 = pos(x, v[2]), y3 = pos(x, v[3]);
    if (c.kind == CoupleKind::EdgeEdge) {
      double s, t;
      closest_on_segments(y0, y1, y2, y3, s, t);
      g.n1 = 2;
      g.alpha[0] = 1.0 - s;
      g.alpha[1] = s;
      g.beta[0] = 1.0 - t;
      g.beta[1] = t;
      g.beta[2] = 0.0;
      g.x1 = y0 + s * (y1 - y0);
      g.x2 = y2 + t * (y3 - y2);
      g.x = (y1 - y0).cross(y3 - y2).squaredNorm();
      g.m = parallel_mollifier(g.x, c.eps, g.dm);
    } else {
      g.n1 = 1;
      g.region = closest_on_triangle(y0, y1, y2, y3, g.beta);
      g.x1 = y0;
      g.x2 = g.beta[0] * y1 + g.beta[1] * y2 + g.beta[2] * y3;
      g.m = 1.0;
      g.dm = 0.0;
    }
    g.r = g.x1 - g.x2;
    g.d = g.r.norm();
    return std::isfinite(g.d) && g.d > 0.0;
  }

  void no_contact(std::size_t q) {
    if (!q_dirty_[q]) return;  // idle since the last step: values zero, spring released
    contact::FrictionState& fs = fric_[q];
    q_diss_[q] = fs.spring.squaredNorm() > 0.0 ? contact::release_friction(fs, couples_[q].kt) : 0.0;
    fs.normal.setZero();
    q_energy_[q] = q_spring_[q] = 0.0;
    q_touch_[q] = q_crossed_[q] = 0;
    q_dist_[q] = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 12; ++k) slot_force_[12 * q + k] = 0.0;
    q_dirty_[q] = q_diss_[q] != 0.0 ? 1 : 0;
  }

  void couple(const double* x, const double* v, double dt, std::size_t q) {
    q_bad_[q] = 0;
    Geometry g;
    const bool ok = geometry(x, q, g);
    const double skin = params_.skin;
    if (!ok) {
      // zero distance (or non-finite): no direction for the force; counted
      const bool close = !std::isfinite(g.d) || g.d < skin;
      no_contact(q);
      q_bad_[q] = close ? 1 : 0;
      return;
    }
    if (g.d >= skin || !(g.m > 0.0)) {
      no_contact(q);
      return;
    }
    const Couple& c = couples_[q];
    const std::int32_t* nd = &slot_node_[4 * q];
    const double K = params_.penalty, gap = skin - g.d;
    const Vec3 n = g.r / g.d;
    const double fn = K * c.area * g.m * gap;  // normal force
    Vec3 f[4];
    for (int k = 0; k < g.n1; ++k) f[k] = (fn * g.alpha[k]) * n;
    for (int k = g.n1; k < 4; ++k) f[k] = (-fn * g.beta[k - g.n1]) * n;
    if (c.kind == CoupleKind::EdgeEdge && g.dm != 0.0) {
      // -dU/dx of the mollifier: coef = 1/2 K A gap^2 dm/dx; dx/de = 2 f x (e x f), dx/df = 2 (e x f) x e
      const Vec3 y0 = pos(x, nd[0]), y1 = pos(x, nd[1]), y2 = pos(x, nd[2]), y3 = pos(x, nd[3]);
      const Vec3 e = y1 - y0, ff = y3 - y2, cr = e.cross(ff);
      const double coef = 0.5 * K * c.area * gap * gap * g.dm;
      const Vec3 ge = 2.0 * ff.cross(cr), gf = 2.0 * cr.cross(e);
      f[0] += coef * ge;
      f[1] -= coef * ge;
      f[2] += coef * gf;
      f[3] -= coef * gf;
    }
    // Friction (side 1 = b, the body whose motion relative to side 2 is du).
    double diss = 0.0, spring = 0.0;
    contact::FrictionState& fs = fric_[q];
    const double mu = params_.friction;
    if (mu > 0.0 && fn > 0.0 && v != nullptr) {
      // compensating nodes: the triangle (slots 1..3) or all 4 of an edge-edge couple
      const int c0 = c.kind == CoupleKind::EdgeEdge ? 0 : 1;
      Vec3 yc[4], vc[4], ctr = Vec3::Zero();
      for (int k = c0; k < 4; ++k) {
        yc[k] = pos(x, nd[k]);
        vc[k] = pos(v, nd[k]);
        ctr += yc[k];
      }
      ctr /= static_cast<double>(4 - c0);
      Eigen::Matrix3d J = Eigen::Matrix3d::Zero();
      Vec3 L = Vec3::Zero();
      for (int k = c0; k < 4; ++k) {
        const Vec3 rho = yc[k] - ctr;
        J += rho.squaredNorm() * Eigen::Matrix3d::Identity() - rho * rho.transpose();
        L += rho.cross(vc[k]);
      }
      // Pseudo-inverse of J, directions with an eigenvalue below kCompensationCut x the largest
      // dropped: a slack membrane folds its triangles flat, and with their nodes nearly on a line
      // the rotation about that line is undetermined; its noise in omega made slips, and booked
      // dissipation, that the nodes' forces did not match (docs/membrane.md, "Friction"). With J+
      // the power identity below holds in every case; only that direction's moment is left out.
      // det J >= cut tr(J)^3 implies lambda_min >= cut lambda_max (det <= lambda_min tr^2): then
      // J+ is the inverse, in closed form; the eigen-decomposition only for the rare flat ones.
      Eigen::Matrix3d Ji = Eigen::Matrix3d::Zero();
      const double tr = J.trace();
      if (J.determinant() >= kCompensationCut * tr * tr * tr && tr > 0.0) {
        Ji = J.inverse();
      } else {
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
        es.computeDirect(J);
        const Vec3 ev = es.eigenvalues();
        const double cut = kCompensationCut * ev.maxCoeff();
        for (int k = 0; k < 3; ++k)
          if (ev[k] > cut) Ji += (1.0 / ev[k]) * es.eigenvectors().col(k) * es.eigenvectors().col(k).transpose();
      }
      const bool invertible = !Ji.isZero(0.0);
      Vec3 v1 = Vec3::Zero(), v2 = Vec3::Zero();
      for (int k = 0; k < g.n1; ++k) v1 += g.alpha[k] * pos(v, nd[k]);
      for (int k = g.n1; k < 4; ++k) v2 += g.beta[k - g.n1] * pos(v, nd[k]);
      Vec3 du = dt * (v1 - v2);
      if (invertible) du -= dt * (Ji * L).cross(g.r);
      const contact::FrictionStep st = contact::coulomb_friction_step(fs, fn, n, du, mu, c.kt);
      const Vec3 F = st.force;
      for (int k = 0; k < g.n1; ++k) f[k] += g.alpha[k] * F;
      for (int k = g.n1; k < 4; ++k) f[k] -= g.beta[k - g.n1] * F;
      if (invertible) {
        const Vec3 lambda = Ji * (-g.r.cross(F));
        for (int k = c0; k < 4; ++k) f[k] += lambda.cross(yc[k] - ctr);
      }
      diss = st.dissipation;
      spring = st.spring_energy;
    } else if (fs.spring.squaredNorm() > 0.0) {
      diss = contact::release_friction(fs, c.kt);
    }
    double* out = &slot_force_[12 * q];
    for (int k = 0; k < 4; ++k)
      for (int i = 0; i < 3; ++i) out[3 * k + i] = f[k][i];
    q_energy_[q] = 0.5 * K * c.area * g.m * gap * gap;
    q_spring_[q] = spring;
    q_diss_[q] = diss;
    q_dist_[q] = g.d;
    q_touch_[q] = 1;
    q_dirty_[q] = 1;
    // crossed: a face-region couple seen from the wrong side of the oriented triangle
    std::uint8_t crossed = 0;
    if (c.kind != CoupleKind::EdgeEdge && g.region == 0) {
      const Vec3 a = pos(x, nd[1]), b = pos(x, nd[2]), cc = pos(x, nd[3]);
      const double side = g.r.dot((b - a).cross(cc - a));
      crossed = c.kind == CoupleKind::NodeOnMembrane ? (side > 0.0) : (side < 0.0);
    }
    q_crossed_[q] = crossed;
  }

  void narrow_phase(const double* x, const double* v, double dt) {
    const std::ptrdiff_t nq = static_cast<std::ptrdiff_t>(couples_.size());
    // a couple whose distance at the search less twice the largest node displacement since is
    // still at least the skin cannot touch: no geometry needed (the same result, no_contact)
    const double reach = params_.skin * (1.0 + 1e-9) + 2.0 * moved_;  // the margin covers round-off
    const bool bound = q_d0_.size() == couples_.size();  // none (a checkpoint of a migration's step): all computed, the same result
    std::size_t evaluated = 0;
#pragma omp parallel for schedule(dynamic, 256) reduction(+ : evaluated) if (nq > 256)
    for (std::ptrdiff_t q = 0; q < nq; ++q) {
      if (bound && q_d0_[static_cast<std::size_t>(q)] >= reach) {
        no_contact(static_cast<std::size_t>(q));
        q_bad_[static_cast<std::size_t>(q)] = 0;
      } else {
        couple(x, v, dt, static_cast<std::size_t>(q));
        ++evaluated;
      }
    }
    stats_.evaluated += evaluated;
    // serial sums in couple order: the same doubles for any thread count
    double ep = 0.0, es = 0.0, ed = 0.0, dmin = std::numeric_limits<double>::infinity();
    std::size_t touch[3] = {0, 0, 0}, bad = 0, crossed = 0;
    for (std::ptrdiff_t q = 0; q < nq; ++q) {
      ep += q_energy_[q];
      es += q_spring_[q];
      ed += q_diss_[q];
      if (q_touch_[q]) {
        ++touch[static_cast<int>(couples_[q].kind)];
        dmin = std::min(dmin, q_dist_[q]);
      }
      bad += q_bad_[q];
      crossed += q_crossed_[q];
    }
    e_penalty_ = ep;
    e_spring_ = es;
    e_friction_ += ed;
    for (int k = 0; k < 3; ++k) stats_.touching[k] = touch[k];
    stats_.degenerate += bad;
    stats_.crossed = crossed;
    stats_.min_distance = dmin;
    scatter_forces();
  }

  // The membrane nodes' forces are summed exactly (core/exact_sum.hpp), and over the ranks on MPI
  // ranks: every rank's particles push on them, and 1 and N ranks give the same bits.
  void build_dense() {
    scatter_.set_exact_nodes(mnode_, n_nodes_);
    scatter_.build(n_nodes_, slot_node_.size(), [&](std::size_t s) { return slot_node_[s]; });
  }
  void scatter_forces() {  // in slot order (core/node_force_scatter.hpp)
    scatter_.clear();
    const std::size_t nq = couples_.size();
    for (std::size_t q = 0; q < nq; ++q)
      if (q_touch_[q])  // the other couples' slots are zero (no_contact)
        for (std::size_t s = 4 * q; s < 4 * q + 4; ++s) scatter_.add(slot_node_[s], &slot_force_[3 * s]);
    if (distributed_) comm_.sum_exact(scatter_.exact().data(), static_cast<int>(scatter_.exact().size()));
    scatter_.finish_exact();
  }
  parallel::Communicator comm_;  // one rank unless set_partition
  bool distributed_ = false;
};

}  // namespace fdem::membrane
