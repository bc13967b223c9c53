// Tests of the contact driver (contact/driver.hpp) and its topology (contact/topology.hpp):
// search vs brute force, exclusion rules around vertices, P2 participation, equal and opposite
// gathered forces, f = -dU/dx, thread determinism, platen forces and work.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <set>
#include <vector>

#include "fdem/contact/driver.hpp"

using namespace fdem::contact;

namespace {

// Loose P1 tets, each its own particle with 4 exterior faces (node ids = vertex ids).
struct Cloud {
  std::vector<double> x;
  std::vector<std::int32_t> cells, vert, part, ext_c, ext_f, cie;
  std::ptrdiff_t n_nodes() const { return static_cast<std::ptrdiff_t>(x.size() / 3); }
  std::ptrdiff_t n_cells() const { return static_cast<std::ptrdiff_t>(cells.size() / 4); }
  void add_tet(const Eigen::Vector3d p[4], const std::int32_t vid[4], std::int32_t particle, int free_mask) {
    const std::int32_t c = static_cast<std::int32_t>(n_cells());
    for (int k = 0; k < 4; ++k) {
      cells.push_back(static_cast<std::int32_t>(n_nodes()));
      for (int d = 0; d < 3; ++d) x.push_back(p[k][d]);
      vert.push_back(vid[k]);
    }
    part.push_back(particle);
    for (int f = 0; f < 4; ++f)
      if (free_mask & (1 << f)) {
        ext_c.push_back(c);
        ext_f.push_back(f);
      }
  }
  Driver driver(double eps, double buffer, double mu = 0.0, double kt_ratio = 0.25) const {
    Params p;
    p.eps_p = eps;
    p.buffer = buffer;
    p.kt_ratio = kt_ratio;
    p.mu.particle_particle = p.mu.broken_interface = p.mu.particle_platen = mu;
    Driver d;
    d.setup(n_nodes(), x.data(), cells.data(), 4, n_cells(), vert.data(), part.data(), ext_c.data(), ext_f.data(),
            static_cast<std::ptrdiff_t>(ext_c.size()), cie.data(), static_cast<std::ptrdiff_t>(cie.size() / 2), p);
    return d;
  }
};

Eigen::Vector3d rnd_vec(std::mt19937_64& g, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  return Eigen::Vector3d(u(g), u(g), u(g));
}

// A random positively oriented tet of size ~s around c.
void random_tet(std::mt19937_64& g, const Eigen::Vector3d& c, double s, Eigen::Vector3d p[4]) {
  for (;;) {
    for (int k = 0; k < 4; ++k) p[k] = c + rnd_vec(g, -0.5 * s, 0.5 * s);
    const double v = (p[1] - p[0]).dot((p[2] - p[0]).cross(p[3] - p[0])) / 6.0;
    if (std::abs(v) > 0.02 * s * s * s) {
      if (v < 0) std::swap(p[2], p[3]);
      return;
    }
  }
}

Aabb box_of(const std::vector<double>& x, const std::int32_t* en, double half) {
  Aabb b;
  for (int d = 0; d < 3; ++d) {
    b.lo[d] = b.hi[d] = x[3 * en[0] + d];
    for (int k = 1; k < 4; ++k) {
      b.lo[d] = std::min(b.lo[d], x[3 * en[k] + d]);
      b.hi[d] = std::max(b.hi[d], x[3 * en[k] + d]);
    }
    b.lo[d] -= half;
    b.hi[d] += half;
  }
  return b;
}
bool overlap(const Aabb& p, const Aabb& q) {
  for (int d = 0; d < 3; ++d)
    if (p.lo[d] > q.hi[d] || q.lo[d] > p.hi[d]) return false;
  return true;
}

// The node positions of a listed pair's two tets (columns: their nodes).
void pair_nodes(const Cloud& cl, const CandidatePair& p, Mat34& xa, Mat34& xb) {
  for (int k = 0; k < 4; ++k)
    for (int d = 0; d < 3; ++d) {
      xa(d, k) = cl.x[3 * cl.cells[4 * p.i + k] + d];
      xb(d, k) = cl.x[3 * cl.cells[4 * p.j + k] + d];
    }
}

std::vector<double> gathered(const Driver& d, std::ptrdiff_t n_nodes) {
  std::vector<double> f(3 * n_nodes, 0.0);
  d.add_forces(f.data(), 1.0);
  return f;
}

}  // namespace

// Dimers (two tets sharing a face, joined by a CIE, some removed) in a random cloud: the
// driver's candidate list equals the brute-force list of inflated-box overlaps minus the pairs
// joined by an intact CIE; and it stays complete under motions below buffer/2.
TEST(ContactDriver, SearchEqualsBruteForceWithCieExclusion) {
  std::mt19937_64 g(7);
  Cloud cl;
  const int n_dimers = 300;
  for (int m = 0; m < n_dimers; ++m) {
    Eigen::Vector3d p[4], q[4];
    random_tet(g, rnd_vec(g, 0, 9), 1.0, p);
    // mirror of p through face 3 (vertices 0,1,2): q shares vertices 0,1,2, apex reflected
    const Eigen::Vector3d n = (p[1] - p[0]).cross(p[2] - p[0]).normalized();
    q[0] = p[0];
    q[1] = p[2];
    q[2] = p[1];
    q[3] = p[3] - 2.0 * n.dot(p[3] - p[0]) * n;
    const std::int32_t base = 5 * m;
    const std::int32_t vp[4] = {base, base + 1, base + 2, base + 3}, vq[4] = {base, base + 2, base + 1, base + 4};
    cl.add_tet(p, vp, m, 0b0111);  // face 3 (opposite vertex 3) is the CIE face
    cl.add_tet(q, vq, m, 0b0111);
    cl.cie.push_back(2 * m);
    cl.cie.push_back(2 * m + 1);
  }
  const double buffer = 0.1;
  Driver d = cl.driver(1e6, buffer);
  std::vector<std::uint8_t> removed(n_dimers, 0);
  for (int m = 0; m < n_dimers; m += 3) removed[m] = 1;
  std::vector<double> v(cl.x.size(), 0.0);
  d.update(cl.x.data(), v.data(), 1e-3, 0.0, removed.data(), n_dimers);
  auto brute = [&](const std::vector<double>& x, double half) {
    std::set<std::pair<int, int>> s;
    for (int i = 0; i < cl.n_cells(); ++i)
      for (int j = i + 1; j < cl.n_cells(); ++j) {
        if (j == i + 1 && i % 2 == 0 && !removed[i / 2]) continue;  // intact CIE
        if (overlap(box_of(x, &cl.cells[4 * i], half), box_of(x, &cl.cells[4 * j], half))) s.insert({i, j});
      }
    return s;
  };
  auto tet_at = [&](const std::vector<double>& x, int i) {
    Mat34 y;
    for (int k = 0; k < 4; ++k)
      for (int r = 0; r < 3; ++r) y(r, k) = x[3 * static_cast<std::size_t>(cl.cells[4 * i + k]) + r];
    return y;
  };
  // listed: the boxes (inflated by buffer/2) overlap and the face-plane separation is at most the buffer
  const auto boxes = brute(cl.x, 0.5 * buffer);
  std::set<std::pair<int, int>> ref;
  for (const auto& p : boxes) {
    const Mat34 a = tet_at(cl.x, p.first), b = tet_at(cl.x, p.second);
    double ext = 0.0;
    for (int r = 0; r < 3; ++r) ext = std::max({ext, a.row(r).maxCoeff() - a.row(r).minCoeff(), b.row(r).maxCoeff() - b.row(r).minCoeff()});
    if (tet_face_separation(a, b) - Driver::kSeparationMargin * ext <= buffer) ref.insert(p);
  }
  std::set<std::pair<int, int>> got;
  for (const auto& p : d.pairs()) got.insert({p.i, p.j});
  std::printf("[ measured ] driver search: %zu pairs listed, %zu with overlapping boxes\n", got.size(), boxes.size());
  EXPECT_GT(ref.size(), 100u);
  EXPECT_LT(ref.size(), boxes.size());
  EXPECT_EQ(got, ref);
  // Motions below buffer/2: no new search, every pair whose tets now intersect is listed.
  std::vector<double> x2 = cl.x;
  for (auto& c : x2) c += std::uniform_real_distribution<double>(-0.28 * buffer, 0.28 * buffer)(g);
  const std::size_t searches = d.stats.searches;
  d.update(x2.data(), v.data(), 1e-3, 0.0, removed.data(), n_dimers);
  EXPECT_EQ(d.stats.searches, searches);
  std::size_t touching = 0;
  for (const auto& p : brute(x2, 0.0)) {
    const TetPairResult r = tet_tet_contact(tet_at(x2, p.first), tet_at(x2, p.second), 1e6);
    if (!r.in_contact) continue;
    ++touching;
    EXPECT_TRUE(got.count(p)) << p.first << " " << p.second;
  }
  EXPECT_GT(touching, 20u);
  // the pairs skipped as provably apart (separation at the search more than twice the largest
  // node move since) are none that touch: a driver searched afresh at x2 gives the same doubles
  auto node_forces = [&](const Driver& dr) {
    std::vector<double> f(cl.x.size(), 0.0);
    const fdem::core::GatherView gv = dr.forces();
    gv.table->add_forces(gv.force, f.data(), gv.scale);
    return f;
  };
  Driver fresh = cl.driver(1e6, buffer);
  fresh.update(x2.data(), v.data(), 1e-3, 0.0, removed.data(), n_dimers);
  EXPECT_EQ(node_forces(d), node_forces(fresh));
  EXPECT_EQ(d.stored_energy(), fresh.stored_energy());
  EXPECT_GT(d.stored_energy(), 0.0);
}

// Six Kuhn tets around the main diagonal of a cube (a ring of 6 CIEs), broken layout: all pairs
// are joined around the diagonal; removing two opposite CIEs of the ring splits it in two, and
// exactly the pairs across the cut (or across a removed CIE) become candidates.
TEST(ContactTopology, VertexStarComponentsDecideEdgeNeighbours) {
  const int perm[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  Cloud cl;
  for (auto& pm : perm) {
    Eigen::Vector3d p[4];
    std::int32_t vid[4];
    int corner = 0;
    p[0] = Eigen::Vector3d::Zero();
    vid[0] = 0;
    for (int k = 0; k < 3; ++k) {
      corner |= 1 << pm[k];
      p[k + 1] = Eigen::Vector3d((corner & 1) ? 1.0 : 0.0, (corner & 2) ? 1.0 : 0.0, (corner & 4) ? 1.0 : 0.0);
      vid[k + 1] = corner;
    }
    if ((p[1] - p[0]).dot((p[2] - p[0]).cross(p[3] - p[0])) < 0) {
      std::swap(p[2], p[3]);
      std::swap(vid[2], vid[3]);
    }
    cl.add_tet(p, vid, 0, 0);
  }
  // CIEs: pairs sharing 3 vertices; the other faces are exterior.
  std::vector<std::array<int, 2>> ring;
  for (int i = 0; i < 6; ++i)
    for (int j = i + 1; j < 6; ++j) {
      int s = 0;
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) s += cl.vert[4 * i + a] == cl.vert[4 * j + b];
      if (s == 3) {
        ring.push_back({i, j});
        cl.cie.push_back(i);
        cl.cie.push_back(j);
      }
    }
  ASSERT_EQ(ring.size(), 6u);
  for (int c = 0; c < 6; ++c)
    for (int f = 0; f < 4; ++f) {
      bool is_cie = false;
      for (auto& r : ring)
        for (int s = 0; s < 2; ++s)
          if (r[s] == c) {
            const int o = r[1 - s];
            bool in_o = false;
            for (int b = 0; b < 4; ++b) in_o = in_o || cl.vert[4 * o + b] == cl.vert[4 * c + f];
            is_cie = is_cie || !in_o;  // vertex f is not in o: face f is the shared face
          }
      if (!is_cie) {
        cl.ext_c.push_back(c);
        cl.ext_f.push_back(f);
      }
    }
  Driver d = cl.driver(1e6, 0.5);
  EXPECT_EQ(d.topo.active.size(), 6u);
  std::vector<std::uint8_t> removed(6, 0);
  std::vector<double> v(cl.x.size(), 0.0);
  d.update(cl.x.data(), v.data(), 1e-3, 0.0, removed.data(), 6);
  EXPECT_EQ(d.pairs().size(), 0u) << "an intact ring: everything joined";
  // Walk the ring: order the cells t0..t5 so that ring CIEs join consecutive ones.
  std::vector<int> order = {ring[0][0]};
  std::vector<int> cie_between(6, -1);
  while (order.size() < 6) {
    const int c = order.back();
    for (std::size_t k = 0; k < ring.size(); ++k) {
      const int o = ring[k][0] == c ? ring[k][1] : (ring[k][1] == c ? ring[k][0] : -1);
      if (o >= 0 && std::find(order.begin(), order.end(), o) == order.end()) {
        cie_between[order.size() - 1] = static_cast<int>(k);
        order.push_back(o);
        break;
      }
    }
  }
  removed[static_cast<std::size_t>(cie_between[0])] = 1;  // between t0, t1
  removed[static_cast<std::size_t>(cie_between[3])] = 1;  // between t3, t4
  d.update(cl.x.data(), v.data(), 1e-3, 0.0, removed.data(), 6);
  std::set<std::pair<int, int>> expect;
  auto side = [&](int cell) {
    const int pos = static_cast<int>(std::find(order.begin(), order.end(), cell) - order.begin());
    return (pos >= 1 && pos <= 3) ? 1 : 0;
  };
  for (int i = 0; i < 6; ++i)
    for (int j = i + 1; j < 6; ++j) {
      bool broken_face = false;
      for (int k : {cie_between[0], cie_between[3]}) broken_face = broken_face || (std::min(ring[k][0], ring[k][1]) == i && std::max(ring[k][0], ring[k][1]) == j);
      if (broken_face || side(i) != side(j)) expect.insert({i, j});
    }
  std::set<std::pair<int, int>> got;
  for (const auto& p : d.pairs()) got.insert({p.i, p.j});
  EXPECT_EQ(got, expect);
  EXPECT_EQ(expect.size(), 9u + 0u);  // 3 x 3 across the cut (the two removed-CIE pairs are among them)
  // The same two CIEs softened instead of removed: the stars split in the same way, but the two
  // face neighbours stay excluded (their CIE still carries compression); the new pairs appear
  // within the softened-rebuild delay of the driver.
  {
    Driver ds = cl.driver(1e6, 0.5);
    std::vector<std::uint8_t> none(6, 0), soft(6, 0);
    soft[static_cast<std::size_t>(cie_between[0])] = soft[static_cast<std::size_t>(cie_between[3])] = 1;
    ds.update(cl.x.data(), v.data(), 1e-3, 0.0, none.data(), 6, none.data());
    EXPECT_EQ(ds.pairs().size(), 0u);
    for (int s = 0; s < 60; ++s) ds.update(cl.x.data(), v.data(), 1e-3, 0.0, none.data(), 6, soft.data());
    std::set<std::pair<int, int>> got_s, expect_s;
    for (const auto& p : ds.pairs()) got_s.insert({p.i, p.j});
    for (const auto& pr : expect) {
      bool face = false;
      for (int k : {cie_between[0], cie_between[3]}) face = face || (std::min(ring[k][0], ring[k][1]) == pr.first && std::max(ring[k][0], ring[k][1]) == pr.second);
      if (!face) expect_s.insert(pr);
    }
    EXPECT_EQ(got_s, expect_s);
    EXPECT_EQ(expect_s.size(), 7u);
  }
  // Shared node indices are always excluded: the same ring as one continuous body.
  Cloud cont = cl;
  for (int c = 0; c < 6; ++c)
    for (int a = 0; a < 4; ++a) cont.cells[4 * c + a] = cont.vert[4 * c + a];
  cont.x.assign(3 * 8, 0.0);
  for (int v8 = 0; v8 < 8; ++v8)
    for (int dd = 0; dd < 3; ++dd) cont.x[3 * v8 + dd] = (v8 >> dd) & 1;
  cont.cie.clear();
  Driver dc = cont.driver(1e6, 0.5);
  std::vector<double> v8(cont.x.size(), 0.0);
  dc.update(cont.x.data(), v8.data(), 1e-3, 0.0, nullptr, 0);
  EXPECT_EQ(dc.pairs().size(), 0u);
}

// 10-node cells: the sub-tets with a face on a free face take part (4 per free face).
TEST(ContactTopology, P2SubTetsOnFreeFacesTakePart) {
  std::vector<double> X;
  const Eigen::Vector3d v[4] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (int a = 0; a < 4; ++a)
    for (int d = 0; d < 3; ++d) X.push_back(v[a][d]);
  for (int e = 0; e < 6; ++e) {
    const Eigen::Vector3d m = 0.5 * (v[kP2Edges[e][0]] + v[kP2Edges[e][1]]);
    for (int d = 0; d < 3; ++d) X.push_back(m[d]);
  }
  std::vector<std::int32_t> cells(10), vert = {0, 1, 2, 3}, part = {0};
  for (int a = 0; a < 10; ++a) cells[a] = a;
  for (int nfree = 1; nfree <= 4; ++nfree) {
    std::vector<std::int32_t> ec, ef;
    for (int f = 0; f < nfree; ++f) {
      ec.push_back(0);
      ef.push_back(f);
    }
    Topology t;
    t.setup(10, X.data(), cells.data(), 10, 1, vert.data(), part.data(), ec.data(), ef.data(), nfree, nullptr, 0);
    std::set<int> expect_active;
    int faces_on = 0;
    for (int e = 0; e < 8; ++e)
      for (int j = 0; j < 4; ++j) {
        const int f = t.elem_face_parent[4 * e + j];
        if (f >= 0) {
          ++faces_on;
          // the sub-face lies on the cell face: its 3 nodes are on the plane of face f
          const Eigen::Vector3d a = v[(f + 1) % 4], b = v[(f + 2) % 4], c = v[(f + 3) % 4];
          const Eigen::Vector3d n = (b - a).cross(c - a);
          for (int k = 0; k < 4; ++k) {
            if (k == j) continue;
            EXPECT_NEAR(n.dot(Eigen::Map<const Eigen::Vector3d>(&X[3 * t.elem_nodes[4 * e + k]]) - a), 0.0, 1e-14);
          }
          if (f < nfree) expect_active.insert(e);
        }
      }
    EXPECT_EQ(faces_on, 16);  // 4 sub-triangles per cell face
    EXPECT_EQ(std::set<int>(t.active.begin(), t.active.end()), expect_active);
    if (nfree == 1) {
      EXPECT_EQ(t.active.size(), 4u);
    }
    if (nfree == 4) {
      EXPECT_EQ(t.active.size(), 8u);
    }
  }
}

// Two 10-node cells joined by a CIE, no exterior face listed: nothing takes part until the CIE
// softens; then every sub-tet of both cells does ("loose" cells, update_active).
TEST(ContactTopology, CellsOfASoftenedCieTakePartWhole) {
  const Eigen::Vector3d v[5] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};
  const int cv[2][4] = {{0, 1, 2, 3}, {4, 1, 3, 2}};  // shared face (1, 2, 3); both positively oriented
  std::vector<double> X;
  std::vector<std::int32_t> cells, vert, part = {0, 0};
  for (int c = 0; c < 2; ++c) {
    for (int a = 0; a < 4; ++a) {
      for (int d = 0; d < 3; ++d) X.push_back(v[cv[c][a]][d]);
      vert.push_back(cv[c][a]);
    }
    for (int e = 0; e < 6; ++e) {
      const Eigen::Vector3d m = 0.5 * (v[cv[c][kP2Edges[e][0]]] + v[cv[c][kP2Edges[e][1]]]);
      for (int d = 0; d < 3; ++d) X.push_back(m[d]);
    }
    for (int k = 0; k < 10; ++k) cells.push_back(10 * c + k);
  }
  const std::int32_t cie[2] = {0, 1};
  Topology t;
  t.setup(20, X.data(), cells.data(), 10, 2, vert.data(), part.data(), nullptr, nullptr, 0, cie, 1);
  EXPECT_EQ(t.active.size(), 0u);
  const std::uint8_t soft = 1;
  EXPECT_EQ(t.sync_softened(&soft, 1), 1);
  EXPECT_EQ(t.active.size(), 16u);
  EXPECT_EQ(t.particle_broken[0], 1);
}

// Overlapping tets of different particles: the gathered nodal forces are the kernel's, sum to
// zero with zero moment (friction included), and are -dU/dx without friction.
TEST(ContactDriver, GatheredForcesEqualAndOppositeAndConservative) {
  std::mt19937_64 g(3);
  Cloud cl;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d p[4];
    random_tet(g, Eigen::Vector3d(0.15 * k, 0.05 * k, 0.0), 1.0, p);
    const std::int32_t vid[4] = {4 * k, 4 * k + 1, 4 * k + 2, 4 * k + 3};
    cl.add_tet(p, vid, k, 0b1111);
  }
  const double eps = 1e6;
  std::vector<double> v(cl.x.size());
  for (auto& c : v) c = std::uniform_real_distribution<double>(-1, 1)(g);
  for (double mu : {0.0, 0.5}) {
    Driver d = cl.driver(eps, 0.05, mu);
    d.update(cl.x.data(), v.data(), 1e-4, 0.0, nullptr, 0);
    d.update(cl.x.data(), v.data(), 1e-4, 1e-4, nullptr, 0);  // second step: springs loaded
    ASSERT_EQ(d.stats.touching, 3u);
    const std::vector<double> f = gathered(d, cl.n_nodes());
    Eigen::Vector3d F = Eigen::Vector3d::Zero(), M = Eigen::Vector3d::Zero();
    double fmax = 0.0;
    for (std::ptrdiff_t n = 0; n < cl.n_nodes(); ++n) {
      const Eigen::Vector3d fn(f[3 * n], f[3 * n + 1], f[3 * n + 2]), xn(cl.x[3 * n], cl.x[3 * n + 1], cl.x[3 * n + 2]);
      F += fn;
      M += xn.cross(fn);
      fmax = std::max(fmax, fn.norm());
    }
    std::printf("[ measured ] 3 overlapping tets, mu = %.1f: |sum f| / max|f| = %.2e, |moment| / (max|f| L) = %.2e\n", mu, F.norm() / fmax, M.norm() / fmax);
    EXPECT_LT(F.norm(), 1e-13 * fmax);
    EXPECT_LT(M.norm(), 1e-13 * fmax);
    if (mu > 0.0) {
      EXPECT_GT(d.spring_energy(), 0.0);
      continue;
    }
    // f = -dU/dx (central differences)
    const double h = 1e-6;
    double worst = 0.0;
    for (std::size_t i = 0; i < cl.x.size(); i += 5) {
      std::vector<double> xp = cl.x, xm = cl.x;
      xp[i] += h;
      xm[i] -= h;
      Driver dp = cl.driver(eps, 0.05), dm = cl.driver(eps, 0.05);
      dp.update(xp.data(), v.data(), 1e-4, 0.0, nullptr, 0);
      dm.update(xm.data(), v.data(), 1e-4, 0.0, nullptr, 0);
      const double fd = -(dp.penalty_energy() - dm.penalty_energy()) / (2 * h);
      worst = std::max(worst, std::abs(fd - f[i]) / fmax);
    }
    std::printf("[ measured ] driver forces vs -dU/dx (central FD): max error / max|f| = %.2e\n", worst);
    EXPECT_LT(worst, 1e-6);
  }
}

// Two tets (two particles) whose nearest features are crossed edges, apart along z by g: no face
// plane separates them. The exact test runs once; then the separating axis it left behind
// rejects the pair at every update. Pressed into contact the axis fails and the exact test
// gives the overlap; parted again, a new axis is found.
TEST(ContactDriver, ASeparatingAxisSkipsTheExactTestsOfAPairThatStaysApart) {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();  // boxes overlap
  const auto place = [&R](Cloud& cl, double g) {
    const double pa[4][3] = {{-1, 0, 0}, {1, 0, 0}, {0, 1, -1}, {0, -1, -1}};
    const double pb[4][3] = {{0, -1, g}, {0, 1, g}, {1, 0, g + 1}, {-1, 0, g + 1}};
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d ya = R * Eigen::Vector3d(pa[k][0], pa[k][1], pa[k][2]), yb = R * Eigen::Vector3d(pb[k][0], pb[k][1], pb[k][2]);
      for (int d = 0; d < 3; ++d) {
        cl.x[3 * k + d] = ya[d];
        cl.x[12 + 3 * k + d] = yb[d];
      }
    }
  };
  Cloud cl;
  Eigen::Vector3d p[4] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ()};
  const std::int32_t va[4] = {0, 1, 2, 3}, vb[4] = {4, 5, 6, 7};
  cl.add_tet(p, va, 0, 0b1111);
  cl.add_tet(p, vb, 1, 0b1111);
  place(cl, 1e-3);
  std::vector<double> v(cl.x.size(), 0.0);
  Driver d = cl.driver(1e6, 0.05);
  const auto exact_now = [&cl]() {
    Mat34 a, b;
    for (int k = 0; k < 4; ++k)
      for (int dd = 0; dd < 3; ++dd) {
        a(dd, k) = cl.x[3 * k + dd];
        b(dd, k) = cl.x[12 + 3 * k + dd];
      }
    return tet_tet_contact(a, b, 1e6);
  };
  for (int s = 0; s < 10; ++s) d.update(cl.x.data(), v.data(), 1e-4, s * 1e-4, nullptr, 0);
  ASSERT_EQ(d.pairs().size(), 1u);
  EXPECT_EQ(d.exact_tests(), 1u);  // the first update only
  EXPECT_EQ(d.stats.touching, 0u);
  EXPECT_EQ(d.penalty_energy(), 0.0);
  place(cl, -1e-3);  // pressed 1e-3 into each other: the held axis no longer separates
  d.update(cl.x.data(), v.data(), 1e-4, 1e-3, nullptr, 0);
  EXPECT_EQ(d.exact_tests(), 2u);
  EXPECT_EQ(d.stats.touching, 1u);
  const TetPairResult r = exact_now();
  ASSERT_TRUE(r.in_contact);
  EXPECT_EQ(d.penalty_energy(), r.energy);
  d.update(cl.x.data(), v.data(), 1e-4, 1.1e-3, nullptr, 0);  // in contact: the exact test every update
  EXPECT_EQ(d.exact_tests(), 3u);
  place(cl, 2e-3);  // parted: one exact test finds no contact and a new axis
  for (int s = 0; s < 5; ++s) d.update(cl.x.data(), v.data(), 1e-4, 1.2e-3 + s * 1e-4, nullptr, 0);
  EXPECT_EQ(d.exact_tests(), 4u);
  EXPECT_EQ(d.stats.touching, 0u);
  EXPECT_EQ(d.penalty_energy(), 0.0);
}

// A cloud of tets drifting rigidly, each its own way, so that pairs approach, touch and part,
// through several searches: at every update the driver's touching couples, penalty energy and
// forces equal those of the exact test run on every listed pair, although the separating axes
// the driver holds leave most of the exact tests of pairs without contact out.
TEST(ContactDriver, SeparatingAxesLeaveOutOnlyExactTestsThatFindNoContact) {
  std::mt19937_64 g(5);
  Cloud cl;
  std::vector<Eigen::Vector3d> drift;
  for (int k = 0; k < 300; ++k) {
    Eigen::Vector3d p[4];
    random_tet(g, rnd_vec(g, 0, 4.5), 1.0, p);
    const std::int32_t vid[4] = {4 * k, 4 * k + 1, 4 * k + 2, 4 * k + 3};
    cl.add_tet(p, vid, k, 0b1111);
    drift.push_back(rnd_vec(g, -2e-3, 2e-3));
  }
  const double eps = 1e6;
  std::vector<double> v(cl.x.size(), 0.0);
  Driver d = cl.driver(eps, 0.05);
  std::size_t listed = 0, touching = 0, edge_apart = 0;
  for (int s = 0; s < 80; ++s) {
    d.update(cl.x.data(), v.data(), 1e-4, s * 1e-4, nullptr, 0);
    std::vector<double> f(cl.x.size(), 0.0);
    double energy = 0.0, fmax = 0.0;
    std::size_t n_touch = 0;
    for (const CandidatePair& p : d.pairs()) {
      Mat34 xa, xb;
      pair_nodes(cl, p, xa, xb);
      const TetPairResult r = tet_tet_contact(xa, xb, eps);
      if (!r.in_contact || r.degenerate) {
        bool boxes = true;  // apart, but neither boxes nor face planes tell: the exact test would run
        for (int dd = 0; dd < 3; ++dd) boxes = boxes && xa.row(dd).maxCoeff() > xb.row(dd).minCoeff() && xb.row(dd).maxCoeff() > xa.row(dd).minCoeff();
        edge_apart += boxes && tet_face_separation(xa, xb) <= 0.0;
        continue;
      }
      ++n_touch;
      energy += r.energy;
      for (int k = 0; k < 4; ++k)
        for (int dd = 0; dd < 3; ++dd) {
          f[3 * cl.cells[4 * p.i + k] + dd] += r.f_a(dd, k);
          f[3 * cl.cells[4 * p.j + k] + dd] += r.f_b(dd, k);
        }
    }
    for (double c : f) fmax = std::max(fmax, std::abs(c));
    ASSERT_EQ(d.stats.touching, n_touch) << "update " << s;
    EXPECT_NEAR(d.penalty_energy(), energy, 1e-12 * energy) << "update " << s;
    const std::vector<double> fd = gathered(d, cl.n_nodes());
    for (std::size_t i = 0; i < f.size(); ++i) ASSERT_NEAR(fd[i], f[i], 1e-12 * fmax) << "update " << s;
    listed += d.pairs().size();
    touching += n_touch;
    for (int k = 0; k < 300; ++k)
      for (int n = 0; n < 4; ++n)
        for (int dd = 0; dd < 3; ++dd) cl.x[3 * (4 * k + n) + dd] += drift[static_cast<std::size_t>(k)][dd];
  }
  std::printf("[ measured ] drifting cloud, 80 updates, %zu searches: %zu listed pair-updates, %zu touching, %zu apart with no "
              "separating face, %zu exact tests\n", d.stats.searches, listed, touching, edge_apart, d.exact_tests());
  EXPECT_GT(d.stats.searches, 3u);
  EXPECT_GT(touching, 1000u);
  EXPECT_GT(edge_apart, 1000u);
  // every touching couple is tested; of the pairs apart that no face plane separates, which the
  // exact test would reject at every update, only a few (one test when it approaches)
  EXPECT_GE(d.exact_tests(), touching);
  EXPECT_LT(d.exact_tests() - touching, edge_apart / 5);
}

// The same candidate forces for 1 and 2 threads, bitwise (a cloud with many overlaps, friction on).
TEST(ContactDriver, BitwiseIdenticalForOneAndTwoThreads) {
  std::mt19937_64 g(11);
  Cloud cl;
  for (int k = 0; k < 1500; ++k) {
    Eigen::Vector3d p[4];
    random_tet(g, rnd_vec(g, 0, 8), 1.0, p);
    const std::int32_t vid[4] = {4 * k, 4 * k + 1, 4 * k + 2, 4 * k + 3};
    cl.add_tet(p, vid, k, 0b1111);
  }
  std::vector<double> v(cl.x.size());
  for (auto& c : v) c = std::uniform_real_distribution<double>(-1, 1)(g);
  std::vector<double> f[2];
  double e[2][3];
  const int saved = omp_get_max_threads();
  for (int t = 0; t < 2; ++t) {
    omp_set_num_threads(t + 1);
    Driver d = cl.driver(1e6, 0.05, 0.4);
    for (int s = 0; s < 3; ++s) d.update(cl.x.data(), v.data(), 1e-3, s * 1e-3, nullptr, 0);
    f[t] = gathered(d, cl.n_nodes());
    e[t][0] = d.penalty_energy();
    e[t][1] = d.spring_energy();
    e[t][2] = d.friction_dissipation();
    if (t == 0) std::printf("[ measured ] cloud of 1500 tets: %zu candidate pairs, %zu touching\n", d.stats.pairs, d.stats.touching);
  }
  omp_set_num_threads(saved);
  EXPECT_TRUE(f[0] == f[1]);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(e[0][k], e[1][k]);
}

// A platen pressed into a fixed tet: the reported platen force is the resultant on the tet,
// and the platen's work equals the stored penalty energy (trapezoidal, second order).
TEST(ContactDriver, PlatenForceAndWork) {
  Cloud cl;
  const Eigen::Vector3d p[4] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.2, 0.3, 1}};
  const std::int32_t vid[4] = {0, 1, 2, 3};
  cl.add_tet(p, vid, 0, 0b1111);
  Driver d = cl.driver(1e6, 0.05, 0.0);
  const double k = 1e7;
  d.add_platen(Eigen::Vector3d(0, 0, 0.999), Eigen::Vector3d(0, 0, -1), k);  // above, touching the apex
  const double vz = -0.3, T = 1.0;
  const double tt[1] = {0.0}, uu[3] = {0, 0, 0};
  d.set_platen_path(0, 1, tt, uu, Eigen::Vector3d(0, 0, vz));
  std::vector<double> v(cl.x.size(), 0.0);
  const int n = 400;
  for (int s = 0; s <= n; ++s) d.update(cl.x.data(), v.data(), T / n, s * T / n, nullptr, 0);
  const std::vector<double> f = gathered(d, cl.n_nodes());
  Eigen::Vector3d F = Eigen::Vector3d::Zero();
  for (int nn = 0; nn < 4; ++nn) F += Eigen::Vector3d(f[3 * nn], f[3 * nn + 1], f[3 * nn + 2]);
  EXPECT_LT((F - d.platens[0].force).norm(), 1e-12 * F.norm());
  EXPECT_NEAR(d.platens[0].normal_force, -F.z(), 1e-12 * F.norm());
  EXPECT_LT(F.z(), 0.0);
  const double U = d.penalty_energy(), W = d.platen_work();
  std::printf("[ measured ] platen pressed 0.3 into a fixed tet in %d steps: W/U - 1 = %.2e\n", n, W / U - 1);
  EXPECT_GT(U, 0.0);
  EXPECT_NEAR(W / U, 1.0, 1e-4);
  // A tet without a free face (inside a body, all faces on CIEs) also takes part in the platen
  // contact: the platen sees the penetrated part of the whole body, so the force and energy do
  // not jump when a crack later frees one of its faces.
  Cloud inner;
  inner.add_tet(p, vid, 0, 0);
  Driver di = inner.driver(1e6, 0.05, 0.0);
  di.add_platen(Eigen::Vector3d(0, 0, 0.999), Eigen::Vector3d(0, 0, -1), k);
  di.set_platen_path(0, 1, tt, uu, Eigen::Vector3d(0, 0, vz));
  EXPECT_EQ(di.topo.active.size(), 0u);
  for (int s = 0; s <= n; ++s) di.update(inner.x.data(), v.data(), T / n, s * T / n, nullptr, 0);
  EXPECT_NEAR(di.penalty_energy(), U, 1e-12 * U) << "the same platen energy as the surface tet";
  EXPECT_NEAR(di.platens[0].normal_force, d.platens[0].normal_force, 1e-12 * std::abs(d.platens[0].normal_force));
}

// Stress control of a platen (Platen::servo_displacement): v = clamp(gain (target - N), +-vmax),
// the stop u.n <= limit holds it without pulling it back. Against a linear sample N = k_s u.n
// the loop converges to N = target (u.n = target / k_s), geometrically at the rate
// 1 - gain k_s dt per update; with a stop below that, it rests on the stop.
TEST(PlatenServo, ConvergesToTheTargetForceOfALinearSampleAndRestsOnItsStop) {
  const double ks = 1e6, target = 500.0, gain = 2e-5, vmax = 0.05, dt = 1e-3;  // gain ks dt = 0.02
  for (const double limit : {std::numeric_limits<double>::infinity(), 2e-4}) {
    Platen p(Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, -2), 1e9);  // normal normalised to -z
    p.set_servo(target, gain, vmax, limit);
    p.has_prev = true;
    double prev = 0.0;
    for (int i = 0; i < 2000; ++i) {
      p.u = p.servo_displacement(dt);
      const double un = p.u.dot(p.normal);
      EXPECT_LE(un, limit);
      EXPECT_EQ(p.u.x(), 0.0);
      EXPECT_LE(std::abs(un - prev), vmax * dt * (1 + 1e-12));  // never faster than vmax
      prev = un;
      p.normal_force = ks * un;
    }
    const double un = p.u.dot(p.normal);
    if (std::isinf(limit)) {
      EXPECT_NEAR(p.normal_force, target, 1e-9 * target);  // (1 - 0.02)^2000 ~ 3e-18
      EXPECT_NEAR(un, target / ks, 1e-12);
    } else {
      EXPECT_EQ(un, limit);  // held exactly at the stop, short of the target force
      EXPECT_LT(p.normal_force, target);
    }
  }
  // more force than the target backs the platen off, even from the stop
  Platen p(Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, -1), 1e9);
  p.set_servo(target, gain, vmax, 0.0);
  p.has_prev = true;
  p.normal_force = 3 * target;
  p.u = p.servo_displacement(dt);
  EXPECT_NEAR(p.u.dot(p.normal), -gain * 2 * target * dt, 1e-18);
  EXPECT_THROW(p.set_servo(target, 0.0, vmax), std::invalid_argument);
  EXPECT_THROW(p.set_servo(target, gain, vmax, std::nan("")), std::invalid_argument);
}

// The driver rejects most candidate pairs on per-step element boxes and face planes before
// tet_tet_contact: the rejection must never drop a pair that tet_tet_contact puts in contact.
// Pairs of tets (each its own particle) mirrored across a face of the first and shifted along its
// normal by -1e-6 .. +1e-6 of the size, i.e. nearly touching, touching at round-off, barely
// overlapping, plus random tets in a cloud: the driver's touching count and penalty energy equal
// those of tet_tet_contact applied to every candidate pair.
TEST(ContactDriver, ElementBoundsRejectOnlyPairsWithoutContact) {
  std::mt19937_64 g(11);
  Cloud cl;
  std::int32_t part = 0;
  const double shifts[] = {-1e-6, -1e-9, -1e-12, -1e-15, 0.0, 1e-15, 1e-12, 1e-9, 1e-6};
  for (int rep = 0; rep < 12; ++rep)
    for (double sh : shifts) {
      Eigen::Vector3d a[4], b[4];
      const Eigen::Vector3d c(3.0 * part, 0.0, 0.0);
      random_tet(g, c, 1.0, a);
      const int f = rep % 4;  // mirror across face f (opposite node f)
      const Eigen::Vector3d o = a[(f + 1) % 4];
      Eigen::Vector3d n = (a[(f + 2) % 4] - o).cross(a[(f + 3) % 4] - o).normalized();
      if (n.dot(a[f] - o) > 0) n = -n;  // outward
      for (int k = 0; k < 4; ++k) b[k] = a[k] - 2.0 * n.dot(a[k] - o) * n + sh * n;
      std::swap(b[2], b[3]);  // mirroring flips the orientation
      const std::int32_t va[4] = {8 * part, 8 * part + 1, 8 * part + 2, 8 * part + 3};
      const std::int32_t vb[4] = {8 * part + 4, 8 * part + 5, 8 * part + 6, 8 * part + 7};
      cl.add_tet(a, va, 2 * part, 0b1111);
      cl.add_tet(b, vb, 2 * part + 1, 0b1111);
      ++part;
    }
  const std::int32_t base = 8 * part;
  for (int k = 0; k < 300; ++k) {  // a cloud of overlapping and separate tets
    Eigen::Vector3d p[4];
    random_tet(g, rnd_vec(g, 0.0, 4.0) + Eigen::Vector3d(0.0, 10.0, 0.0), 1.0, p);
    const std::int32_t vid[4] = {base + 4 * k, base + 4 * k + 1, base + 4 * k + 2, base + 4 * k + 3};
    cl.add_tet(p, vid, 2 * part + k, 0b1111);
  }
  const double eps = 1e6;
  std::vector<double> v(cl.x.size(), 0.0);
  Driver d = cl.driver(eps, 0.05);
  d.update(cl.x.data(), v.data(), 1e-4, 0.0, nullptr, 0);
  std::size_t touching = 0;
  double energy = 0.0;
  for (const CandidatePair& p : d.pairs()) {
    Mat34 xa, xb;
    pair_nodes(cl, p, xa, xb);
    const TetPairResult r = tet_tet_contact(xa, xb, eps);
    if (r.in_contact && !r.degenerate) {
      ++touching;
      energy += r.energy;
    }
  }
  std::printf("[ measured ] %zu candidate pairs, %zu in contact (driver %zu)\n", d.pairs().size(), touching, d.stats.touching);
  EXPECT_GT(touching, 50u);
  EXPECT_EQ(d.stats.touching, touching);
  EXPECT_NEAR(d.penalty_energy(), energy, 1e-12 * energy);
}

// The entry check (Stats::entry_energy): a couple that a search lists enters apart, thanks to
// the buffer, so its first penalty energy is zero; one that overlapped while it was excluded
// brings that overlap in at once. Two tets joined by a CIE overlap through their common face
// (excluded while the CIE is intact); when the CIE goes, the couple enters with exactly the
// penalty energy of that overlap. A third tet driven into them from afar through several
// searches enters apart and adds nothing.
TEST(ContactDriver, EntryEnergyMeasuresOverlapsBroughtInAtOnce) {
  Cloud cl;
  Eigen::Vector3d p[4] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.3, 0.3, 1.0}};
  Eigen::Vector3d q[4] = {{0, 0, 0}, {0, 1, 0}, {1, 0, 0}, {0.3, 0.3, -1.0}};
  for (auto& y : q) y[2] += 0.02;  // q pushed 0.02 into p through the common face
  const std::int32_t vp[4] = {0, 1, 2, 3}, vq[4] = {0, 2, 1, 4};
  cl.add_tet(p, vp, 0, 0b0111);
  cl.add_tet(q, vq, 0, 0b0111);
  cl.cie = {0, 1};
  Eigen::Vector3d c[4] = {{0.2, 0.2, 1.3}, {1.2, 0.2, 1.3}, {0.2, 1.2, 1.3}, {0.2, 0.2, 2.3}};
  const std::int32_t vc[4] = {5, 6, 7, 8};
  cl.add_tet(c, vc, 1, 0b1111);
  const double buffer = 0.1;
  Driver d = cl.driver(1e6, buffer);
  std::vector<double> v(cl.x.size(), 0.0);
  std::vector<std::uint8_t> removed = {0};
  d.update(cl.x.data(), v.data(), 1e-3, 0.0, removed.data(), 1);
  d.update(cl.x.data(), v.data(), 1e-3, 0.0, removed.data(), 1);
  EXPECT_EQ(d.stats.touching, 0u);  // the intact CIE excludes the overlapping pair
  EXPECT_EQ(d.stats.entry_energy, 0.0);
  removed[0] = 1;
  d.update(cl.x.data(), v.data(), 1e-3, 0.0, removed.data(), 1);
  const double U = d.penalty_energy();
  EXPECT_GT(U, 0.0);
  EXPECT_EQ(d.stats.touching, 1u);
  EXPECT_EQ(d.stats.entries_touching, 1u);
  EXPECT_EQ(d.stats.entry_energy, U);  // all of it came in with the couple
  EXPECT_EQ(d.stats.entry_energy_max, U);
  // the third tet comes down onto p in steps of 0.2 buffer, through several searches
  const std::size_t searches = d.stats.searches;
  for (int s = 0; s < 40; ++s) {
    for (int k = 0; k < 4; ++k) cl.x[3 * (8 + k) + 2] -= 0.2 * buffer * 0.5;
    d.update(cl.x.data(), v.data(), 1e-3, 0.0, removed.data(), 1);
  }
  std::printf("[ measured ] entry energy %.3e J (the CIE's overlap, penalty %.3e J); %zu searches while the third tet "
              "came in, couples touching %zu, penalty energy now %.3e J\n", d.stats.entry_energy, U,
              d.stats.searches - searches, d.stats.touching, d.penalty_energy());
  EXPECT_GE(d.stats.searches - searches, 3u);
  EXPECT_EQ(d.stats.touching, 2u);  // it touches p now
  EXPECT_GT(d.penalty_energy(), U);
  EXPECT_EQ(d.stats.entry_energy, U);  // and brought no overlap in
  EXPECT_EQ(d.stats.entries_touching, 1u);
}
