// fdem::contact::Driver — the contact force F_c of Eq. (1) at x_n, a core::ForceTerm (paper
// Sect. 2.1: detection, potential-function contact, Coulomb friction; the rigid platens of
// Sect. 3). It combines contact/topology.hpp (who takes part, which pairs never touch),
// broad_phase.hpp (candidates), potential.hpp (tet-tet and tet-plane forces -dU/dx),
// friction.hpp (a spring per couple) and platens.hpp.
// Calling rule: update() (compute() for the solver) once per step at (x_n, v_{n-1/2}), after the
// cohesive term, whose removal and softened flags it reads (attach_cohesive), and before the
// bulk sweep. It searches again only when needed (a node moved more than buffer/2, a platen
// moved, the free faces changed). Units: SI (eps_p Pa, platen penalty Pa/m, N, J).
// Energies: stored = penalty U of all couples + friction springs (E_s); friction dissipation,
// slip and released springs (E_f); platen work (W, trapezoidal in the platen motion).
// Errors: Params::validate and set-up throw std::invalid_argument naming the problem.
// Threads: every pair writes its own slots, the couples in contact add them to their nodes in
// slot order (serially), energies are summed in pair order: bitwise the same for any thread count.
// MPI ranks (set_partition, docs/parallel.md): each rank computes the couples with an element of
// its own particles, on ghost copies of the other ranks' elements near them (parallel::NodeHalo):
// elements its model holds too (the whole model on every rank), or, for a model of its own
// particles only, ghost elements received at every search (set_ghost_elements); update() is
// then collective.
// Doc: docs/contact.md.
#pragma once

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "fdem/contact/broad_phase.hpp"
#include "fdem/cohesive/elements.hpp"
#include "fdem/core/exact_sum.hpp"
#include "fdem/core/node_force_scatter.hpp"
#include "fdem/core/slot_gather.hpp"
#include "fdem/core/term.hpp"
#include "fdem/contact/platens.hpp"
#include "fdem/contact/potential.hpp"
#include "fdem/contact/topology.hpp"
#include "fdem/contact/friction.hpp"
#include "fdem/parallel/communicator.hpp"
#include "fdem/parallel/global_ids.hpp"
#include "fdem/parallel/halo.hpp"

namespace fdem {
namespace contact {

struct Params {
  double eps_p = 0.0;      ///< penalty of the potential phi = 4 min(lambda) [Pa]
  double kt_ratio = 0.0;   ///< tangential penalty of a couple / normal face stiffness (see header)
  double buffer = 0.0;     ///< search buffer [m] (> 0): listed when closer than this; re-search at buffer/2
  FrictionCoefficients mu;

  void validate() const {
    if (!(eps_p > 0.0) || !std::isfinite(eps_p)) throw std::invalid_argument("contact: eps_p must be positive and finite, got " + std::to_string(eps_p));
    if (!(kt_ratio > 0.0) || !std::isfinite(kt_ratio)) throw std::invalid_argument("contact: kt_ratio must be positive and finite, got " + std::to_string(kt_ratio));
    if (!(buffer > 0.0) || !std::isfinite(buffer)) throw std::invalid_argument("contact: the search buffer must be positive and finite, got " + std::to_string(buffer));
    mu.validate();
  }
};

struct Stats {
  std::size_t pairs = 0;            ///< tet-tet candidate pairs now
  std::size_t platen_pairs = 0;     ///< tet-platen candidates now
  std::size_t touching = 0;         ///< tet-tet couples in contact at the last update
  std::size_t touching_platen = 0;  ///< tet-platen couples in contact at the last update
  std::size_t active = 0;           ///< participating elements
  std::size_t searches = 0;         ///< candidate searches since set-up
  std::size_t updates = 0;          ///< updates since set-up
  std::size_t degenerate = 0;       ///< degenerate tet-tet evaluations (flat element; forces zero), cumulative
  // Entry check: a couple listed by a search enters apart (the buffer), so its first penalty
  // energy is zero unless it overlapped unseen (excluded until a CIE went, or missed). That
  // energy appears without work in E_s: these sums measure it (cumulative, booked couples).
  double entry_energy = 0.0;        ///< sum of the penalty energies of newly listed couples at their first step [J]
  double entry_energy_max = 0.0;    ///< the largest of them [J]
  std::size_t entries_touching = 0;  ///< newly listed couples already in contact at their first step
  double t_search = 0.0;            ///< wall time in the search (rebuild test + rebuilds) [s]
  double t_narrow = 0.0;            ///< wall time in the narrow phase + friction [s]
  double t_update = 0.0;            ///< wall time of the updates [s]
};

struct PlatenPair {
  std::int32_t platen, elem;
  friend bool operator<(const PlatenPair& a, const PlatenPair& b) { return a.platen < b.platen || (a.platen == b.platen && a.elem < b.elem); }
  friend bool operator==(const PlatenPair& a, const PlatenPair& b) { return a.platen == b.platen && a.elem == b.elem; }
};

class Driver : public core::ForceTerm {
 public:
  /// Separation margin of the pair list, x the pair's extent [-]: far above the touch tolerances.
  static constexpr double kSeparationMargin = 1e-6;
  Topology topo;
  Params params;
  std::vector<Platen> platens;
  Stats stats;

  bool enabled() const { return topo.n_cells > 0; }

  /// Topology (see Topology::setup) and parameters.
  void setup(std::ptrdiff_t n_nodes, const double* X, const std::int32_t* cells, int nn, std::ptrdiff_t n_cells,
             const std::int32_t* vertex_ids, const std::int32_t* particle, const std::int32_t* ext_cells,
             const std::int32_t* ext_faces, std::ptrdiff_t n_ext, const std::int32_t* cie_cells, std::ptrdiff_t n_cie,
             const Params& p) {
    p.validate();
    params = p;
    topo.setup(n_nodes, X, cells, nn, n_cells, vertex_ids, particle, ext_cells, ext_faces, n_ext, cie_cells, n_cie);
    node_ids_ = parallel::GlobalIds::identity(topo.n_nodes);
    elem_ids_ = parallel::GlobalIds::identity(topo.n_elems);
    n_particles_ = 0;
    for (std::int32_t q : topo.particle) n_particles_ = std::max<std::ptrdiff_t>(n_particles_, q + 1);
    x_ref_.assign(X, X + 3 * n_nodes);
    bp_ = BroadPhase(p.buffer);
    kface_.resize(static_cast<std::size_t>(topo.n_elems));
    amax_.resize(static_cast<std::size_t>(topo.n_elems));
    for (std::ptrdiff_t e = 0; e < topo.n_elems; ++e) {
      const double* A = &topo.elem_area[static_cast<std::size_t>(4 * e)];
      const double a = std::max({A[0], A[1], A[2], A[3]});
      amax_[static_cast<std::size_t>(e)] = a;
      kface_[static_cast<std::size_t>(e)] = 8.0 * params.eps_p * a * a / (3.0 * topo.elem_volume[static_cast<std::size_t>(e)]);
    }
    pairs_.clear();
    separation_.clear();
    sep_axis_.clear();  // sized with pairs_ (rebuild, merge_couples, load)
    sep_state_.clear();
    ppairs_.clear();
    fric_.clear();
    pfric_.clear();
    build_dense_gather();
    slot_force_.clear();
    dirty_ = true;
    e_friction_ = e_penalty_ = e_spring_ = 0.0;
    stats = Stats{};
    stats.active = topo.active.size();
  }

  /// Distributes the contact over the ranks of c (docs/parallel.md): particle_owner[p] = the
  /// rank of particle p (n_particles of them), cie_global[k] = the topology CIE of this rank's
  /// cohesive CIE k (its own particles' CIEs, increasing; attach_cohesive then takes those).
  /// Every rank keeps its model's topology (the whole one, or its own particles' with
  /// set_ghost_elements); it computes the couples with an element of its own
  /// and books their energies once (the couple's first element's rank). From then on update()
  /// is collective. A one-rank communicator changes nothing.
  /// cie_place[k] (topology CIE k; nullptr: the whole model's CIEs, each rank's in increasing
  /// order) = its place among its owner's cohesive CIEs, whose flags the owner sends at a search.
  void set_partition(const parallel::Communicator& c, const std::int32_t* particle_owner, std::ptrdiff_t n_particles,
                     const std::int32_t* cie_global, std::ptrdiff_t n_cie_local, const std::int32_t* cie_place = nullptr,
                     std::ptrdiff_t n_place = 0) {
    if (c.serial()) return;
    check_owners(particle_owner, n_particles, c);
    comm_ = c;
    distributed_ = true;
    assign_owners(particle_owner, cie_global, n_cie_local, cie_place, n_place);
    removed_all_.assign(static_cast<std::size_t>(topo.n_cie), 0);
    softened_all_.assign(static_cast<std::size_t>(topo.n_cie), 0);
    dirty_ = true;
  }
  /// A migration (docs/parallel.md, "Migration"): the particles' ranks are now particle_owner,
  /// this rank's CIEs cie_global (attach_cohesive then takes the new ones). The CIE flags of the
  /// last search are kept; the couples are those of merge_couples; the next update searches.
  void repartition(const std::int32_t* particle_owner, std::ptrdiff_t n_particles, const std::int32_t* cie_global, std::ptrdiff_t n_cie_local,
                   const std::int32_t* cie_place = nullptr, std::ptrdiff_t n_place = 0) {
    if (!distributed_) throw std::logic_error("contact: repartition of a driver that is not distributed (set_partition first)");
    if (ghosts_) throw std::logic_error("contact: no migration with ghost elements (each rank's model holds its own particles)");
    check_owners(particle_owner, n_particles, comm_);
    assign_owners(particle_owner, cie_global, n_cie_local, cie_place, n_place);
    cie_.reset();
    dirty_ = true;
  }
  /// This rank's couples with their friction springs (tet pairs and platen pairs), as bytes for
  /// merge_couples on the ranks of a migration.
  std::vector<std::uint8_t> couple_records() const {
    core::Archive a;
    std::vector<CandidatePair> p(pairs_);  // named by global element numbers: the ranks' models differ
    for (CandidatePair& q : p) q = {elem_global(q.i), elem_global(q.j)};
    std::vector<PlatenPair> pp(ppairs_);
    for (PlatenPair& q : pp) q.elem = elem_ids_.global(q.elem);
    a.put(p);
    save_states(a, fric_);
    a.put(pp);
    save_states(a, pfric_);
    return std::move(a.bytes);
  }
  /// The couples of every rank (couple_records, in rank order), after repartition: this rank
  /// keeps those with an element of its own, a couple computed on two ranks once (the springs
  /// are alike). The next update's search carries their springs over as after any search.
  void merge_couples(const std::vector<std::vector<std::uint8_t>>& parts) {
    if (ghosts_) throw std::logic_error("contact: no migration with ghost elements (each rank's model holds its own particles)");
    std::vector<std::pair<CandidatePair, FrictionState>> tt;
    std::vector<std::pair<PlatenPair, FrictionState>> tp;
    for (const auto& bytes : parts) {
      core::Archive a(bytes);
      std::vector<CandidatePair> p;
      std::vector<PlatenPair> pp;
      std::vector<FrictionState> f, pf;
      a.get(p);
      load_states(a, f);
      a.get(pp);
      load_states(a, pf);
      if (!a.done() || f.size() != p.size() || pf.size() != pp.size()) throw std::invalid_argument("contact: malformed couple records");
      for (std::size_t q = 0; q < p.size(); ++q) {
        const CandidatePair c{elem_ids_.local(p[q].i), elem_ids_.local(p[q].j)};
        const bool mine = (c.i >= 0 && owned(c.i)) || (c.j >= 0 && owned(c.j));
        if (!mine) continue;
        if (c.i < 0 || c.j < 0)
          throw std::runtime_error("contact: a couple of element " + std::to_string(c.i < 0 ? p[q].i : p[q].j) + " with this rank's " +
                                   "element came to a rank whose model does not hold it");
        tt.emplace_back(c, f[q]);
      }
      for (std::size_t q = 0; q < pp.size(); ++q) {
        const std::int32_t e = elem_ids_.local(pp[q].elem);
        if (e >= 0 && owned(e)) tp.emplace_back(PlatenPair{pp[q].platen, e}, pf[q]);
      }
    }
    auto by_key = [](const auto& a, const auto& b) { return a.first < b.first; };
    auto same = [](const auto& a, const auto& b) { return a.first == b.first; };
    std::stable_sort(tt.begin(), tt.end(), by_key);
    tt.erase(std::unique(tt.begin(), tt.end(), same), tt.end());
    std::stable_sort(tp.begin(), tp.end(), by_key);
    tp.erase(std::unique(tp.begin(), tp.end(), same), tp.end());
    pairs_.clear();
    fric_.clear();
    for (const auto& e : tt) {
      pairs_.push_back(e.first);
      fric_.push_back(e.second);
    }
    ppairs_.clear();
    pfric_.clear();
    for (const auto& e : tp) {
      ppairs_.push_back(e.first);
      pfric_.push_back(e.second);
    }
    list_pair_elems();
    separation_.clear();
    sep_axis_.assign(3 * pairs_.size(), 0.0);  // none held: the next search seeks them anew
    sep_state_.assign(pairs_.size(), 0);
    dirty_ = true;
  }
 private:
  void check_owners(const std::int32_t* particle_owner, std::ptrdiff_t n_particles, const parallel::Communicator& c) const {
    if (n_particles < n_particles_) throw std::invalid_argument("contact: the partition has " + std::to_string(n_particles) + " particles, the topology " + std::to_string(n_particles_));
    for (std::ptrdiff_t p = 0; p < n_particles; ++p)
      if (particle_owner[p] < 0 || particle_owner[p] >= c.size()) throw std::invalid_argument("contact: particle " + std::to_string(p) + " has no rank of the communicator");
  }
  void assign_owners(const std::int32_t* particle_owner, const std::int32_t* cie_global, std::ptrdiff_t n_cie_local,
                     const std::int32_t* cie_place, std::ptrdiff_t n_place) {
    elem_owner_.resize(static_cast<std::size_t>(topo.n_elems));
    for (std::ptrdiff_t e = 0; e < topo.n_elems; ++e)
      elem_owner_[static_cast<std::size_t>(e)] = particle_owner[topo.particle[static_cast<std::size_t>(topo.cell_of(static_cast<std::int32_t>(e)))]];
    cie_owner_.resize(static_cast<std::size_t>(topo.n_cie));
    for (std::ptrdiff_t k = 0; k < topo.n_cie; ++k)
      cie_owner_[static_cast<std::size_t>(k)] = particle_owner[topo.particle[static_cast<std::size_t>(topo.cie_cells[static_cast<std::size_t>(2 * k)])]];
    cie_global_.assign(cie_global, cie_global + n_cie_local);
    for (std::size_t k = 0; k < cie_global_.size(); ++k)
      if (cie_global_[k] < 0 || cie_global_[k] >= topo.n_cie || cie_owner_[static_cast<std::size_t>(cie_global_[k])] != comm_.rank() || (k > 0 && cie_global_[k] <= cie_global_[k - 1]))
        throw std::invalid_argument("contact: cie_global must list this rank's CIEs of the topology, increasing");
    cie_place_.clear();
    if (cie_place) {
      if (n_place != topo.n_cie) throw std::invalid_argument("contact: cie_place must give one place per topology CIE");
      std::vector<std::vector<std::uint8_t>> seen(static_cast<std::size_t>(comm_.size()));
      for (std::ptrdiff_t k = 0; k < n_place; ++k) {
        auto& s = seen[static_cast<std::size_t>(cie_owner_[static_cast<std::size_t>(k)])];
        const std::int32_t q = cie_place[k];
        if (q < 0) throw std::invalid_argument("contact: cie_place must be non-negative");
        if (static_cast<std::size_t>(q) >= s.size()) s.resize(static_cast<std::size_t>(q) + 1, 0);
        if (s[static_cast<std::size_t>(q)]++) throw std::invalid_argument("contact: two CIEs of one rank have the same cie_place");
      }
      cie_place_.assign(cie_place, cie_place + n_place);
    }
  }

 public:
  /// The whole model's numbers of this model's nodes and contact elements (increasing: a model
  /// of some of the particles, in their order), by which the ranks name what they exchange.
  /// Until called (or with n = 0): the identity, this model is the whole one.
  void set_global_numbers(const std::int32_t* node_global, std::ptrdiff_t n_nodes, const std::int32_t* elem_global, std::ptrdiff_t n_elems) {
    if (n_nodes != 0 && n_nodes != topo.n_nodes) throw std::invalid_argument("contact: one global number per node, " + std::to_string(topo.n_nodes));
    if (n_elems != 0 && n_elems != topo.n_elems) throw std::invalid_argument("contact: one global number per element, " + std::to_string(topo.n_elems));
    node_ids_ = n_nodes ? parallel::GlobalIds::table(node_global, n_nodes, "contact nodes") : parallel::GlobalIds::identity(topo.n_nodes);
    elem_ids_ = n_elems ? parallel::GlobalIds::table(elem_global, n_elems, "contact elements") : parallel::GlobalIds::identity(topo.n_elems);
  }
  /// Ghost elements (docs/parallel.md, "Ghost elements"): each rank's model
  /// holds its own particles only; at a search every rank sends every other its active elements
  /// that come within the buffer of that rank's particles (their nodes' positions and
  /// velocities, whole-model numbers and face stiffnesses), and the receiver appends them as
  /// ghost elements, their nodes kept current every step. The couples are then those of one
  /// process, in its order (sorted by whole-model element numbers). After set_partition.
  void set_ghost_elements(bool on) {
    if (on && !distributed_) throw std::logic_error("contact: set_ghost_elements before set_partition");
    if (stats.searches > 0) throw std::logic_error("contact: set_ghost_elements after a search (the couples would refer to other elements)");
    ghosts_ = on;
    en_ext_.assign(topo.elem_nodes.begin(), topo.elem_nodes.end());
    ghost_elem_global_.clear();
    ghost_node_global_.clear();
    xe_.assign(3 * static_cast<std::size_t>(topo.n_nodes), 0.0);
    ve_.assign(3 * static_cast<std::size_t>(topo.n_nodes), 0.0);
    kface_.resize(static_cast<std::size_t>(topo.n_elems));
    elem_owner_.resize(static_cast<std::size_t>(topo.n_elems));
    dirty_ = true;
  }
  std::size_t n_ghost_elements() const { return ghost_elem_global_.size(); }
  bool distributed() const { return distributed_; }
  int rank() const { return comm_.rank(); }
  std::size_t n_ghost_nodes() const { return halo_.n_ghost(); }

  /// Adds a platen (plane through point with the normal into the allowed side, penalty k
  /// [Pa/m]); it starts fixed (set_platen_path to move it). Returns its index.
  std::size_t add_platen(const Eigen::Vector3d& point, const Eigen::Vector3d& normal, double k) {
    platens.emplace_back(point, normal, k);
    dirty_ = true;
    return platens.size() - 1;
  }

  void set_platen_servo(std::size_t k, double target, double gain, double vmax, double limit) {
    if (k >= platens.size()) throw std::invalid_argument("contact: no platen " + std::to_string(k));
    platens[k].set_servo(target, gain, vmax, limit);
  }

  void set_platen_path(std::size_t k, std::size_t n, const double* t, const double* u, const Eigen::Vector3d& v_after) {
    if (k >= platens.size()) throw std::invalid_argument("contact: no platen " + std::to_string(k));
    platens[k].set_path(n, t, u, v_after);
    dirty_ = true;
  }

  /// The contact forces at positions x (x_n) with velocities v (v_{n-1/2}) for the step dt, at
  /// time t; removed = the CIEs' removal flags (n_cie of them; nullptr if there are no CIEs).
  void update(const double* x, const double* v, double dt, double t, const std::uint8_t* removed, std::ptrdiff_t n_removed,
              const std::uint8_t* softened = nullptr) {
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    if (ghosts_) {  // this model's nodes, then the ghost nodes (kept from the last exchange)
      std::copy(x, x + 3 * topo.n_nodes, xe_.begin());
      std::copy(v, v + 3 * topo.n_nodes, ve_.begin());
      x = xe_.data();
      v = ve_.data();
    }
    bool search = dirty_;
    if (topo.n_cie > 0) {
      if (!removed) throw std::invalid_argument("contact: the topology has CIEs but no removal flags were given");
      if (topo.sync_removed(removed, n_removed) > 0) search = true;
      // A softened CIE only lifts exclusions between cells that still touch with (almost) no
      // overlap, so its new pairs may wait a few steps: a search at every softening event is
      // costly (docs/contact.md Sect. 2).
      if (softened && topo.sync_softened(softened, n_removed) > 0) soft_pending_ = true;
      if (soft_pending_ && updates_since_build_ >= kSoftenedRebuildEvery) search = true;
    }
    const std::size_t np = platens.size();
    u_now_.resize(np);
    du_platen_.resize(np);
    for (std::size_t k = 0; k < np; ++k) {
      u_now_[k] = platens[k].servo ? platens[k].servo_displacement(dt) : platens[k].displacement(t);
      du_platen_[k] = platens[k].has_prev ? Eigen::Vector3d(u_now_[k] - platens[k].u) : Eigen::Vector3d::Zero();
      search = search || (u_now_[k] - platens[k].u_build).norm() > 0.5 * params.buffer;
    }
    if (distributed_) {
      // one decision for all ranks: any rank's reason, the largest move of any rank's nodes
      // the ghost nodes are this term's to write: the solver does not advance another rank's
      // nodes (set_owned_nodes), so their slots in its state carry the owners' values (with
      // ghost elements they are in xe_ and ve_ instead)
      double* xw = const_cast<double*>(x);
      double* vw = const_cast<double*>(v);
      double d[2] = {search ? 1.0 : 0.0, bp_.max_displacement(x)};
      comm_.max(d, 2);
      moved_ = d[1];
      search = d[0] > 0.0 || moved_ > 0.5 * params.buffer;
      if (search) refresh_remote(xw, vw, removed, n_removed, softened);
      else halo_.exchange(comm_, xw, vw);
      if (ghosts_) {  // refresh_remote has renewed the ghost nodes (and may have moved the arrays)
        x = xe_.data();
        v = ve_.data();
      }
    } else if (!search) {
      moved_ = bp_.max_displacement(x);  // +inf before the first search
      search = moved_ > 0.5 * params.buffer;
    }
    if (search) {
      rebuild(x);
      moved_ = 0.0;
      soft_pending_ = false;
      updates_since_build_ = 0;
    }
    ++updates_since_build_;
    const auto t1 = clock::now();
    narrow_phase(x, v, dt);
    const auto t2 = clock::now();
    // Platens: resultants (serial, fixed order) and their work.
    for (std::size_t k = 0; k < np; ++k) {
      Platen& P = platens[k];
      // exact sums (core/exact_sum.hpp): on MPI ranks every rank's elements press on the platen,
      // and 1 and N ranks give the same force (a servo moves the platen by it)
      core::ExactSum S[4];
      for (std::size_t r = pp_begin_[k]; r < pp_begin_[k + 1]; ++r) {
        for (int d = 0; d < 3; ++d) S[d].add(p_res_[3 * r + static_cast<std::size_t>(d)]);
        S[3].add(p_normal_[r]);
      }
      if (distributed_) comm_.sum_exact(S, 4);
      const Eigen::Vector3d F(S[0].value(), S[1].value(), S[2].value());
      const double N = S[3].value();
      if (P.has_prev) P.work += 0.5 * (P.force + F).dot(u_now_[k] - P.u);
      P.force = F;
      P.normal_force = N;
      P.u = u_now_[k];
      P.has_prev = true;
    }
    const std::ptrdiff_t nq = static_cast<std::ptrdiff_t>(q_energy_.size());
    if (search && stats.searches > 1) book_entries();  // the first search lists the couples of the initial state
    e_friction_ += booked_sum(q_diss_.data(), nq);
    e_penalty_ = booked_sum(q_energy_.data(), nq);
    e_spring_ = booked_sum(q_spring_.data(), nq);
    std::size_t touch = 0, touch_p = 0;
    for (std::size_t q = 0; q < pairs_.size(); ++q) touch += q_touch_[q] & booked(q);
    for (std::size_t q = pairs_.size(); q < q_touch_.size(); ++q) touch_p += q_touch_[q];
    stats.touching = touch;
    stats.touching_platen = touch_p;
    stats.updates++;
    stats.t_search += std::chrono::duration<double>(t1 - t0).count();
    stats.t_narrow += std::chrono::duration<double>(t2 - t1).count();
    stats.t_update += std::chrono::duration<double>(clock::now() - t0).count();
  }

  /// Adds the contact force on node n (gathered in the fixed slot order) to out[3].
  void node_force(std::ptrdiff_t n, double* out) const { scatter_.table().add_node_force(n, scatter_.force(), out); }

  /// f[node*3 + d] += scale x contact force (all nodes).
  void add_forces(double* f, double scale) const { scatter_.table().add_forces(scatter_.force(), f, scale); }

  double penalty_energy() const { return e_penalty_; }   ///< U of all couples at the last update [J]
  double spring_energy() const { return e_spring_; }     ///< friction springs at the last update [J]
  double stored_energy() const { return e_penalty_ + e_spring_; }

  // --- The force-term protocol (core/term.hpp) ----------------------------------------------
  /// The cohesive elements whose removals free faces (the CIEs of the topology, in its order).
  void attach_cohesive(std::shared_ptr<const cohesive::Elements> c) {
    const std::ptrdiff_t expect = distributed_ ? static_cast<std::ptrdiff_t>(cie_global_.size()) : topo.n_cie;
    if (c && (c->n_cie != expect || c->n_nodes != topo.n_nodes))
      throw std::invalid_argument("contact: built for " + std::to_string(expect) + " CIEs on " + std::to_string(topo.n_nodes) + " nodes, given " +
                                  std::to_string(c->n_cie) + " CIEs on " + std::to_string(c->n_nodes));
    cie_ = std::move(c);
  }
  const char* name() const override { return "contact"; }
  std::ptrdiff_t term_nodes() const override { return topo.n_nodes; }
  void compute(const core::StepState& s) override {
    if (distributed_ && topo.n_cie > 0) {  // this rank's CIEs into the topology's numbering
      for (std::size_t k = 0; k < cie_global_.size(); ++k) {
        removed_all_[static_cast<std::size_t>(cie_global_[k])] = cie_ ? cie_->broken[k] : 0;
        softened_all_[static_cast<std::size_t>(cie_global_[k])] = cie_ ? cie_->softened[k] : 0;
      }
      update(s.x, s.v_half, s.dt, s.t, removed_all_.data(), topo.n_cie, softened_all_.data());
      return;
    }
    const bool coh = cie_ && cie_->n_cie > 0;
    update(s.x, s.v_half, s.dt, s.t, coh ? cie_->broken.data() : nullptr, coh ? cie_->n_cie : 0, coh ? cie_->softened.data() : nullptr);
  }
  core::GatherView forces() const override { return scatter_.view(); }
  core::TermEnergy energy() const override { return {platen_work(), stored_energy(), 0.0, friction_dissipation()}; }
  void begin(const core::StepState&) override { reset_work(); }
  void save(core::Archive& a) const override {
    a.tag("contact", topo.n_elems);
    a.tag("platens", static_cast<std::int64_t>(platens.size()));
    topo.save_dynamic(a);
    bp_.save_reference(a);
    for (const Platen& p : platens) p.save(a);
    a.put(dirty_);
    a.put(soft_pending_);
    a.put(updates_since_build_);
    a.put(pairs_);
    a.put(separation_);  // the pairs' distance bounds: a resumed run skips the pairs an uninterrupted one does
    a.put(sep_axis_);    // and their separating axes: it runs the exact tests an uninterrupted one does
    a.put(sep_state_);
    a.put(ppairs_);
    save_states(a, fric_);
    save_states(a, pfric_);
    a.put(pp_begin_);
    a.put(q_energy_);
    a.put(q_spring_);
    a.put(q_diss_);
    a.put(q_touch_);
    a.put(q_dirty_);
    a.put(p_res_);
    a.put(p_normal_);
    a.put(slot_force_);
    a.put(static_cast<std::uint64_t>(u_now_.size()));
    for (std::size_t k = 0; k < u_now_.size(); ++k) {
      a.put_vec(u_now_[k]);
      a.put_vec(du_platen_[k]);
    }
    for (double v : {e_friction_, e_penalty_, e_spring_}) a.put(v);
    a.put(stats);
    if (distributed_) {
      a.tag("ranks", comm_.size());
      a.put(removed_all_);
      a.put(softened_all_);
      a.tag("ghost elements", ghosts_ ? 1 : 0);
      if (ghosts_) {
        a.put(en_ext_);
        a.put(ghost_elem_global_);
        a.put(ghost_node_global_);
        a.put(kface_);
        a.put(elem_owner_);
        // the ghost nodes as last received: the next update's rebuild test reads them
        a.put(std::vector<double>(xe_.begin() + 3 * topo.n_nodes, xe_.end()));
        a.put(std::vector<double>(ve_.begin() + 3 * topo.n_nodes, ve_.end()));
        a.put(keys_);
        a.put(pair_kt_);
        a.put(pair_booked_);
      }
    }
  }
  /// A search at the next update, whatever moved (benchmarks: the distance bounds of a fresh list).
  void request_search() { dirty_ = true; }
  void load(core::Archive& a) override {
    a.expect("contact", topo.n_elems);
    a.expect("platens", static_cast<std::int64_t>(platens.size()));
    topo.load_dynamic(a);
    bp_.load_reference(a);
    for (Platen& p : platens) p.load(a);
    a.get(dirty_);
    a.get(soft_pending_);
    a.get(updates_since_build_);
    a.get(pairs_);
    list_pair_elems();
    a.get(separation_);
    if (!separation_.empty() && separation_.size() != pairs_.size()) throw std::invalid_argument("contact: the checkpoint's pair bounds do not match its pairs");
    a.get(sep_axis_);
    a.get(sep_state_);
    if (sep_state_.size() != pairs_.size() || sep_axis_.size() != 3 * pairs_.size())
      throw std::invalid_argument("contact: the checkpoint's separating axes do not match its pairs");
    a.get(ppairs_);
    load_states(a, fric_);
    load_states(a, pfric_);
    a.get(pp_begin_);
    a.get(q_energy_);
    a.get(q_spring_);
    a.get(q_diss_);
    a.get(q_touch_);
    a.get(q_dirty_);
    q_exact_.assign(pairs_.size(), 0);  // not state: the first update after the restore sets it
    a.get(p_res_);
    a.get(p_normal_);
    a.get(slot_force_);
    std::uint64_t n = 0;
    a.get(n);
    u_now_.resize(static_cast<std::size_t>(n));
    du_platen_.resize(static_cast<std::size_t>(n));
    for (std::size_t k = 0; k < u_now_.size(); ++k) {
      a.get_vec(u_now_[k]);
      a.get_vec(du_platen_[k]);
    }
    for (double* v : {&e_friction_, &e_penalty_, &e_spring_}) a.get(*v);
    a.get(stats);
    if (distributed_) {
      a.expect("ranks", comm_.size());
      a.get(removed_all_);
      a.get(softened_all_);
      a.expect("ghost elements", ghosts_ ? 1 : 0);
      if (ghosts_) {
        a.get(en_ext_);
        a.get(ghost_elem_global_);
        a.get(ghost_node_global_);
        a.get(kface_);
        a.get(elem_owner_);
        std::vector<double> gx, gv;
        a.get(gx);
        a.get(gv);
        a.get(keys_);
        a.get(pair_kt_);
        a.get(pair_booked_);
        const std::size_t ng = ghost_node_global_.size(), ne = static_cast<std::size_t>(topo.n_elems) + ghost_elem_global_.size();
        if (en_ext_.size() != 4 * ne || kface_.size() != ne || elem_owner_.size() != ne || gx.size() != 3 * ng ||
            gv.size() != 3 * ng || keys_.size() != pairs_.size() || pair_kt_.size() != pairs_.size() || pair_booked_.size() != pairs_.size())
          throw std::invalid_argument("contact: the checkpoint's ghost elements do not match its pairs");
        const std::int32_t n_all = static_cast<std::int32_t>(static_cast<std::size_t>(topo.n_nodes) + ng);
        bool ok = std::equal(topo.elem_nodes.begin(), topo.elem_nodes.end(), en_ext_.begin());
        for (std::size_t k = topo.elem_nodes.size(); k < en_ext_.size() && ok; ++k) ok = en_ext_[k] >= topo.n_nodes && en_ext_[k] < n_all;
        for (const CandidatePair& p : pairs_) ok = ok && p.i >= 0 && p.j >= 0 && static_cast<std::size_t>(p.i) < ne && static_cast<std::size_t>(p.j) < ne;
        for (std::int32_t r : elem_owner_) ok = ok && r >= 0 && r < comm_.size();
        if (!ok) throw std::invalid_argument("contact: the checkpoint's ghost elements are not of this model");
        xe_.resize(3 * static_cast<std::size_t>(topo.n_nodes));
        ve_.resize(3 * static_cast<std::size_t>(topo.n_nodes));
        xe_.insert(xe_.end(), gx.begin(), gx.end());
        ve_.insert(ve_.end(), gv.begin(), gv.end());
      }
      build_halo();  // collective: every rank loads its own checkpoint
    }
    build_dense_gather();  // derived from the candidate pairs and the slots
    scatter_forces();
  }
  double friction_dissipation() const { return e_friction_; }  ///< cumulative [J]
  /// Tet pairs that passed the box and face-plane tests into tet_tet_contact since set-up.
  std::size_t exact_tests() const { return exact_tests_; }
  double platen_work() const {
    double w = 0.0;
    for (const Platen& p : platens) w += p.work;
    return comm_.rank() == 0 ? w : 0.0;  // the platens are the same on every rank: booked once
  }
  /// Zeroes the platens' work (the solver's initialise(): W counts from there).
  void reset_work() {
    for (Platen& p : platens) p.work = 0.0;
  }

  const std::vector<CandidatePair>& pairs() const { return pairs_; }
  /// Per tet pair, what its last update cost: bit 0 = it reached the exact test, bit 1 = it
  /// touches (the work estimate of a rebalance, fdem/physics/contact.py; not state).
  std::vector<std::uint8_t> pair_work_flags() const {
    std::vector<std::uint8_t> out(pairs_.size(), 0);
    for (std::size_t q = 0; q < pairs_.size() && q < q_exact_.size(); ++q)
      out[q] = static_cast<std::uint8_t>((q_exact_[q] ? 1 : 0) | (q_touch_[q] ? 2 : 0));
    return out;
  }
  const std::vector<PlatenPair>& platen_pairs() const { return ppairs_; }
  /// Tangential penalty of a tet-tet couple [N/m].
  double kt_pair(const CandidatePair& p) const {
    return params.kt_ratio * std::min(kface_[static_cast<std::size_t>(p.i)], kface_[static_cast<std::size_t>(p.j)]);
  }
  double kt_platen(const PlatenPair& p) const {
    return params.kt_ratio * platens[static_cast<std::size_t>(p.platen)].penalty * amax_[static_cast<std::size_t>(p.elem)];
  }
  ContactPairType pair_type(const CandidatePair& p) const {
    if (is_ghost(p.i) || is_ghost(p.j)) return ContactPairType::ParticleParticle;  // another rank's particle
    return topo.particle[static_cast<std::size_t>(topo.cell_of(p.i))] == topo.particle[static_cast<std::size_t>(topo.cell_of(p.j))]
               ? ContactPairType::BrokenInterface
               : ContactPairType::ParticleParticle;
  }
  /// Smallest height 3V/A over the faces that are, or may become, contact surface [m].
  double min_face_height() const {
    if (hmin_whole_ > 0.0) return hmin_whole_;  // the whole model's (set_min_face_height)
    double h = std::numeric_limits<double>::infinity();
    for (std::ptrdiff_t e = 0; e < topo.n_elems; ++e)
      for (int j = 0; j < 4; ++j)
        if (face_may_touch(e, j)) h = std::min(h, 3.0 * topo.elem_volume[static_cast<std::size_t>(e)] / topo.elem_area[static_cast<std::size_t>(4 * e + j)]);
    return h;
  }
  /// The whole model's min_face_height, when this model holds some of its particles (the
  /// stiffness model and bound of the stable step use it).
  void set_min_face_height(double h) {
    if (!(h > 0.0) || !std::isfinite(h)) throw std::invalid_argument("contact: the whole model's min face height must be > 0");
    hmin_whole_ = h;
  }
  /// The height 3V/A of each of those faces [m] and its element: the terms of mean_face_height,
  /// for the whole model's mean from the ranks' models of some particles (fdem.physics.contact).
  void face_heights(std::vector<std::int32_t>& elems, std::vector<double>& heights) const {
    elems.clear();
    heights.clear();
    for (std::ptrdiff_t e = 0; e < topo.n_elems; ++e)
      for (int j = 0; j < 4; ++j)
        if (face_may_touch(e, j)) {
          elems.push_back(static_cast<std::int32_t>(e));
          heights.push_back(3.0 * topo.elem_volume[static_cast<std::size_t>(e)] / topo.elem_area[static_cast<std::size_t>(4 * e + j)]);
        }
  }
  /// Mean height 3V/A over the same faces [m] (the default platen penalty is 8 eps_p / this).
  double mean_face_height() const {
    double s = 0.0;
    std::size_t n = 0;
    for (std::ptrdiff_t e = 0; e < topo.n_elems; ++e)
      for (int j = 0; j < 4; ++j)
        if (face_may_touch(e, j)) {
          s += 3.0 * topo.elem_volume[static_cast<std::size_t>(e)] / topo.elem_area[static_cast<std::size_t>(4 * e + j)];
          ++n;
        }
    return n ? s / static_cast<double>(n) : 0.0;
  }

  /// Bound of the largest squared frequency added by contact, for nodal masses mass [node]:
  /// every face that is or may become contact surface is taken loaded by face-to-face contact
  /// (normal and tangential stiffness per face node, reference normals) plus the stiffest
  /// platen; omega^2 <= max_a 2 lambda_max(S_a) / m_a as for the CIEs. Derivation:
  /// docs/contact.md Sect. 8.
  double omega2_bound(const double* mass) const override {
    const std::vector<Eigen::Matrix3d> S = face_springs();
    double w2 = 0.0;
    for (std::size_t v = 0; v < S.size(); ++v) {
      if (S[v].isZero(0.0)) continue;
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
      es.computeDirect(S[v], Eigen::EigenvaluesOnly);
      w2 = std::max(w2, 2.0 * es.eigenvalues().maxCoeff() / mass[v]);
    }
    return w2;
  }

  /// The bound's model as an operator: a grounded spring 2 S_a at every node. A spring k
  /// between nodes a and b, [k -k; -k k], is below diag(2k, 2k) (their difference [k k; k k] is
  /// positive semi-definite), so these springs bound any set of the face springs in contact.
  bool add_stiffness(const double* v, double* Kv) const override {
    const std::vector<Eigen::Matrix3d> S = face_springs();
    for (std::size_t a = 0; a < S.size(); ++a)
      Eigen::Map<Eigen::Vector3d>(Kv + 3 * a) += 2.0 * S[a] * Eigen::Map<const Eigen::Vector3d>(v + 3 * a);
    return true;
  }

 private:
  struct ElementExclusion {
    const Topology* t;
    // a ghost element (set_ghost_elements: ids from topo.n_elems on) is another rank's: never
    // excluded with this rank's, and two ghosts are not this rank's couple
    bool operator()(std::int32_t i, std::int32_t j) const {
      if (i >= t->n_elems || j >= t->n_elems) return i >= t->n_elems && j >= t->n_elems;
      return t->elements_excluded(i, j);
    }
  };

  BroadPhase bp_;
  bool dirty_ = true;
  bool soft_pending_ = false;            // softened CIEs not yet seen by a search
  std::size_t updates_since_build_ = 0;
  static constexpr std::size_t kSoftenedRebuildEvery = 50;
  std::vector<double> kface_, amax_;        // [elem] (ghost elements: kface_ only; amax_ serves the platens, own elements)
  std::vector<double> x_ref_;               // [node][3] reference positions
  Eigen::Vector3d ref_x(std::int32_t v) const { return Eigen::Map<const Eigen::Vector3d>(&x_ref_[3 * static_cast<std::size_t>(v)]); }
  std::vector<CandidatePair> pairs_, old_pairs_;
  std::vector<FrictionState> fric_, old_fric_;
  std::vector<PlatenPair> ppairs_, old_ppairs_;
  std::vector<FrictionState> pfric_, old_pfric_;
  std::vector<std::size_t> pp_begin_;        // [platen + 1] first platen pair of each platen
  std::vector<std::int64_t> match_;
  std::vector<std::uint8_t> used_;
  // Per couple q (tet-tet q < n_pairs, then the platen pairs), per step.
  std::vector<double> q_energy_, q_spring_, q_diss_;
  std::vector<std::uint8_t> q_touch_, q_dirty_;
  std::vector<std::uint8_t> q_exact_;  // [tet pair] 1 = the last update ran its exact test (the work estimate; not state)
  // [tet pair] A separating axis (unit, from element i towards j) found when the exact test last
  // saw no contact; while the nodes stay apart along it by more than the plane margin the pair is
  // rejected without the exact test, with the same result. sep_state_: 0 = none sought since it
  // last touched or since the search, 1 = axis held, 2 = none found (not sought again until then).
  std::vector<double> sep_axis_, old_sep_axis_;
  std::vector<std::uint8_t> sep_state_, old_sep_state_;
  std::vector<double> p_res_, p_normal_;     // [platen pair][3], [platen pair]: force of the platen on the tet
  // Force slots: tet-tet q -> slots 8q..8q+7 (a's nodes, then b's); platen pair r -> 8 n_pairs + 4r + k.
  std::vector<double> slot_force_;
  std::vector<double> box_, plane_;  // per-step element bounds (element_bounds), not state
  std::vector<std::int32_t> pair_elems_;  // the elements of the candidate pairs, increasing (derived)
  void list_pair_elems() {
    pair_elems_.clear();
    for (const CandidatePair& p : pairs_) {
      pair_elems_.push_back(p.i);
      pair_elems_.push_back(p.j);
    }
    std::sort(pair_elems_.begin(), pair_elems_.end());
    pair_elems_.erase(std::unique(pair_elems_.begin(), pair_elems_.end()), pair_elems_.end());
  }
  std::vector<double> separation_;    // [pair] face-plane separation at the search less the margin (checkpointed: not state, but it decides the cost)
  double moved_ = 0.0;                // largest node move since the search [m]
  bool skip_ = false;
  core::NodeForceScatter scatter_;     // the contact forces of the last update, per node
  std::size_t exact_tests_ = 0;        // tet pairs that reached tet_tet_contact, cumulative (not state)
  std::shared_ptr<const cohesive::Elements> cie_;
  std::vector<Eigen::Vector3d> u_now_, du_platen_;
  double e_friction_ = 0.0, e_penalty_ = 0.0, e_spring_ = 0.0;

  // Serial sum in index order: deterministic for any thread count, and no parallel region
  // (the update opens only one, the narrow phase: on a shared machine every region can wait a
  // scheduler slice for a descheduled thread). O(pairs), negligible next to the narrow phase.
  static double sum(const double* a, std::ptrdiff_t n) {
    double s = 0.0;
    for (std::ptrdiff_t i = 0; i < n; ++i) s += a[i];
    return s;
  }

  // Per node S_a = sum over its faces that may touch of A/3 (k_n n n^T + k_s (I - n n^T)) with
  // the reference normals (docs/contact.md Sect. 8); zero at the other nodes.
  std::vector<Eigen::Matrix3d> face_springs() const {
    std::vector<Eigen::Matrix3d> S(static_cast<std::size_t>(topo.n_nodes), Eigen::Matrix3d::Zero());
    if (!enabled()) return S;
    const double hmin = min_face_height();
    if (!std::isfinite(hmin)) return S;
    double kpl = 0.0;
    for (const Platen& p : platens) kpl = std::max(kpl, p.penalty);
    for (std::ptrdiff_t e = 0; e < topo.n_elems; ++e)
      for (int j = 0; j < 4; ++j) {
        if (!face_may_touch(e, j)) continue;
        const double A = topo.elem_area[static_cast<std::size_t>(4 * e + j)];
        const double h = 3.0 * topo.elem_volume[static_cast<std::size_t>(e)] / A;
        const double kn = (4.0 * params.eps_p * (1.0 / h + 1.0 / hmin) + kpl) * A / 3.0;
        const double ks = 4.0 * params.kt_ratio * 8.0 * params.eps_p / h * A / 3.0;
        const std::int32_t* en = &topo.elem_nodes[static_cast<std::size_t>(4 * e)];
        const std::int32_t a = en[(j + 1) % 4], b = en[(j + 2) % 4], c = en[(j + 3) % 4];
        Eigen::Vector3d n = (ref_x(b) - ref_x(a)).cross(ref_x(c) - ref_x(a));
        n /= n.norm();
        const Eigen::Matrix3d Sf = ks * Eigen::Matrix3d::Identity() + (kn - ks) * n * n.transpose();
        for (const std::int32_t v : {a, b, c}) S[static_cast<std::size_t>(v)] += Sf;
      }
    return S;
  }

  bool face_may_touch(std::ptrdiff_t e, int j) const {
    const int f = topo.elem_face_parent[static_cast<std::size_t>(4 * e + j)];
    return f >= 0 && topo.face_may_free[static_cast<std::size_t>(4 * topo.cell_of(e) + f)];
  }

  // The nodes of element e: the topology's, or a ghost element's (ghost nodes from topo.n_nodes on).
  const std::int32_t* enodes(std::int32_t e) const {
    return ghosts_ ? &en_ext_[4 * static_cast<std::size_t>(e)] : &topo.elem_nodes[4 * static_cast<std::size_t>(e)];
  }
  bool is_ghost(std::int32_t e) const { return e >= topo.n_elems; }
  std::int32_t elem_global(std::int32_t e) const {
    return is_ghost(e) ? ghost_elem_global_[static_cast<std::size_t>(e - topo.n_elems)] : elem_ids_.global(e);
  }
  Mat34 gather(const double* x, std::int32_t e) const {
    Mat34 y;
    const std::int32_t* en = enodes(e);
    for (int k = 0; k < 4; ++k)
      for (int d = 0; d < 3; ++d) y(d, k) = x[3 * static_cast<std::size_t>(en[k]) + static_cast<std::size_t>(d)];
    return y;
  }
  Eigen::Vector3d point_velocity(const double* v, std::int32_t e, const Eigen::Vector4d& w) const {
    Eigen::Vector3d u = Eigen::Vector3d::Zero();
    const std::int32_t* en = enodes(e);
    for (int k = 0; k < 4; ++k) u += w[k] * Eigen::Map<const Eigen::Vector3d>(v + 3 * static_cast<std::size_t>(en[k]));
    return u;
  }

  // --- Distribution (set_partition) ------------------------------------------------------------
  parallel::Communicator comm_;  // one rank unless set_partition
  bool distributed_ = false;
  std::vector<std::int32_t> elem_owner_;               // [elem] rank
  std::vector<std::int32_t> cie_owner_, cie_global_;   // [cie] rank; [this rank's CIE] topology CIE
  std::vector<std::int32_t> cie_place_;                // [cie] place among its owner's flags (empty: increasing order)
  parallel::GlobalIds node_ids_, elem_ids_;            // the whole model's numbers (set_global_numbers)
  double hmin_whole_ = 0.0;                            // set_min_face_height (0: this model's own)
  std::ptrdiff_t n_particles_ = 0;                     // the topology's particles (setup)
  std::vector<std::uint8_t> removed_all_, softened_all_;  // [cie] flags in the topology's numbering
  double own_box_[6] = {0, 0, 0, 0, 0, 0};                // box of this rank's active elements at the last search
  std::vector<std::uint32_t> fresh_;                      // [node] stamp of the search that last received it
  std::uint32_t stamp_ = 0;
  parallel::NodeHalo halo_;
  // Ghost elements (set_ghost_elements): the other ranks' active elements near this rank's
  // particles, received at each search and numbered after the topology's (topo.n_elems + k);
  // their nodes after its nodes (topo.n_nodes + k). x and v are read from xe_ and ve_: this
  // model's nodes copied at every update, then the ghost nodes from their owners.
  bool ghosts_ = false;
  std::vector<std::int32_t> en_ext_;               // [elem][4] the topology's elements' nodes, then the ghosts'
  std::vector<std::int32_t> ghost_elem_global_;    // [ghost element] whole-model number
  std::vector<std::int32_t> ghost_node_global_;    // [ghost node] whole-model number
  std::vector<double> xe_, ve_;                    // [node][3] this model's nodes, then the ghost nodes
  std::vector<CandidatePair> keys_, old_keys_;     // [pair] its elements' whole-model numbers (i < j): the pair order
  std::vector<double> pair_kt_, old_pair_kt_;      // [pair] tangential penalty (a ghost's number changes at a search)
  std::vector<std::uint8_t> pair_booked_, old_pair_booked_;  // [pair] this rank books its energies
  std::ptrdiff_t n_all_elems() const { return ghosts_ ? static_cast<std::ptrdiff_t>(en_ext_.size() / 4) : topo.n_elems; }
  std::ptrdiff_t n_ghost_node_slots() const { return static_cast<std::ptrdiff_t>(ghost_node_global_.size()); }

  bool owned(std::int32_t e) const { return !distributed_ || elem_owner_[static_cast<std::size_t>(e)] == comm_.rank(); }
  // Couple q's energies are booked by one rank: a tet pair's by its first element's rank.
  std::uint8_t booked(std::size_t q) const { return q >= pairs_.size() || owned(pairs_[q].i) ? 1 : 0; }
  double booked_sum(const double* a, std::ptrdiff_t n) const {
    if (!distributed_) return sum(a, n);
    double s = 0.0;
    for (std::ptrdiff_t i = 0; i < n; ++i)
      if (booked(static_cast<std::size_t>(i))) s += a[i];
    return s;
  }
  // Before a search: the CIE flags of every rank (not with ghost elements: a model of own
  // particles holds only its own CIEs), then from every other rank the current nodes of its
  // elements that come within the buffer of the box of this rank's own (the only ones a couple
  // of this rank can involve; search_elements looks at no other), or those elements themselves
  // as ghosts (exchange_ghosts).
  void refresh_remote(double* x, double* v, const std::uint8_t* removed, std::ptrdiff_t n_removed, const std::uint8_t* softened) {
    const int me = comm_.rank(), size = comm_.size();
    // the other ranks' CIE flags: a model of its own particles (ghost elements) holds none of theirs
    if (!ghosts_) {  // every rank takes part, also one whose model has no CIEs
      std::vector<std::uint8_t> flags;  // this rank's CIEs: bit 0 removed, bit 1 softened
      for (std::int32_t g : cie_global_)
        flags.push_back(static_cast<std::uint8_t>((removed[g] ? 1 : 0) | (softened && softened[g] ? 2 : 0)));
      std::vector<int> counts;
      const std::vector<std::uint8_t> fa = comm_.allgatherv(flags, &counts);
      std::vector<std::size_t> next(static_cast<std::size_t>(size), 0);
      for (int r = 1; r < size; ++r) next[static_cast<std::size_t>(r)] = next[static_cast<std::size_t>(r) - 1] + static_cast<std::size_t>(counts[static_cast<std::size_t>(r) - 1]);
      std::vector<std::size_t> first(next);
      for (std::ptrdiff_t k = 0; k < topo.n_cie; ++k) {  // by place, or each rank's CIEs in increasing order
        const std::size_t r = static_cast<std::size_t>(cie_owner_[static_cast<std::size_t>(k)]);
        const std::size_t at = cie_place_.empty() ? next[r]++ : first[r] + static_cast<std::size_t>(cie_place_[static_cast<std::size_t>(k)]);
        if (!cie_place_.empty() && static_cast<std::size_t>(cie_place_[static_cast<std::size_t>(k)]) >= static_cast<std::size_t>(counts[r]))
          throw std::runtime_error("contact: rank " + std::to_string(r) + " sent fewer CIE flags than the places of its CIEs here");
        const std::uint8_t f = fa[at];
        removed_all_[static_cast<std::size_t>(k)] = f & 1;
        softened_all_[static_cast<std::size_t>(k)] = (f >> 1) & 1;
      }
      if (topo.n_cie > 0) {
        topo.sync_removed(removed_all_.data(), n_removed);
        if (softened) topo.sync_softened(softened_all_.data(), n_removed);
      }
    }
    // the box of this rank's active elements, and every rank's
    for (int d = 0; d < 3; ++d) {
      own_box_[d] = std::numeric_limits<double>::infinity();
      own_box_[3 + d] = -std::numeric_limits<double>::infinity();
    }
    for (std::int32_t e : topo.active)
      if (owned(e)) {
        double a[6];
        elem_box(x, e, a);
        for (int d = 0; d < 3; ++d) {
          own_box_[d] = std::min(own_box_[d], a[d]);
          own_box_[3 + d] = std::max(own_box_[3 + d], a[3 + d]);
        }
      }
    // and the box of each of its particles' active elements: an element can pair with another
    // rank's only if it comes within the buffer of one of that rank's particles' boxes
    std::vector<double> pbox;
    {
      std::vector<std::int32_t> slot(static_cast<std::size_t>(n_topo_particles()), -1);
      for (std::int32_t e : topo.active)
        if (owned(e)) {
          double a[6];
          elem_box(x, e, a);
          std::int32_t& k = slot[static_cast<std::size_t>(particle_of(e))];
          if (k < 0) {
            k = static_cast<std::int32_t>(pbox.size() / 6);
            pbox.insert(pbox.end(), a, a + 6);
          }
          double* b = &pbox[6 * static_cast<std::size_t>(k)];
          for (int d = 0; d < 3; ++d) b[d] = std::min(b[d], a[d]), b[3 + d] = std::max(b[3 + d], a[3 + d]);
        }
    }
    std::vector<int> nbox;
    const std::vector<double> boxes = comm_.allgatherv(std::vector<double>(own_box_, own_box_ + 6));
    const std::vector<double> pboxes = comm_.allgatherv(pbox, &nbox);
    if (ghosts_) {
      exchange_ghosts(x, v, boxes, pboxes, nbox);
      return;
    }
    std::vector<std::vector<std::int32_t>> ids(static_cast<std::size_t>(size));
    std::vector<std::vector<double>> vals(static_cast<std::size_t>(size));
    std::vector<std::int32_t> mark(static_cast<std::size_t>(topo.n_nodes), 0);  // r + 1: listed for rank r
    const std::vector<std::vector<std::int32_t>> send = elements_near_ranks(x, boxes, pboxes, nbox);
    for (int r = 0; r < size; ++r) {
      std::vector<std::int32_t>& out = ids[static_cast<std::size_t>(r)];
      for (std::int32_t e : send[static_cast<std::size_t>(r)]) {
        for (int k = 0; k < 4; ++k) {
          const std::int32_t n = topo.elem_nodes[4 * static_cast<std::size_t>(e) + static_cast<std::size_t>(k)];
          if (mark[static_cast<std::size_t>(n)] != r + 1) {
            mark[static_cast<std::size_t>(n)] = r + 1;
            out.push_back(n);
          }
        }
      }
      for (std::int32_t n : out)
        for (const double* src : {x, v})
          for (int d = 0; d < 3; ++d) vals[static_cast<std::size_t>(r)].push_back(src[3 * static_cast<std::size_t>(n) + static_cast<std::size_t>(d)]);
      for (std::int32_t& n : out) n = node_ids_.global(n);  // named by the whole model's numbers
    }
    const std::vector<std::vector<std::int32_t>> in_ids = comm_.alltoallv(ids);
    const std::vector<std::vector<double>> in_vals = comm_.alltoallv(vals);
    ++stamp_;
    fresh_.resize(static_cast<std::size_t>(topo.n_nodes), 0);
    for (int r = 0; r < size; ++r) {
      if (r == me) continue;
      const auto& ni = in_ids[static_cast<std::size_t>(r)];
      const double* b = in_vals[static_cast<std::size_t>(r)].data();
      for (const std::int32_t g : ni) {
        const std::int32_t n = node_ids_.local(g);
        if (n < 0)
          throw std::runtime_error("contact: rank " + std::to_string(r) + " sent node " + std::to_string(g) + " of an element near rank " +
                                   std::to_string(me) + "'s particles, which its model does not hold (a model of some particles needs set_ghost_elements)");
        for (double* dst : {x, v})
          for (int d = 0; d < 3; ++d) dst[3 * static_cast<std::size_t>(n) + static_cast<std::size_t>(d)] = *b++;
        fresh_[static_cast<std::size_t>(n)] = stamp_;
      }
    }
  }
  // For every other rank r (boxes: every rank's box; pboxes, nbox: its particles' boxes, 6
  // doubles each, gathered in rank order), this rank's active elements within the buffer of r's
  // box and of one of r's particles' boxes, in the order of topo.active; none for this rank.
  std::vector<std::vector<std::int32_t>> elements_near_ranks(const double* x, const std::vector<double>& boxes, const std::vector<double>& pboxes,
                                                             const std::vector<int>& nbox) const {
    const int me = comm_.rank(), size = comm_.size();
    std::vector<std::vector<std::int32_t>> out(static_cast<std::size_t>(size));
    std::size_t first_box = 0;
    for (int r = 0; r < size; ++r) {
      const std::size_t n_r = static_cast<std::size_t>(nbox[static_cast<std::size_t>(r)]) / 6;
      const double* P = pboxes.data() + first_box;
      first_box += 6 * n_r;
      if (r == me) continue;
      const double* B = &boxes[6 * static_cast<std::size_t>(r)];
      for (std::int32_t e : topo.active) {
        if (!owned(e)) continue;
        double a[6];
        elem_box(x, e, a);
        if (!boxes_near(a, B)) continue;
        bool near = false;
        for (std::size_t k = 0; k < n_r && !near; ++k) near = boxes_near(a, P + 6 * k);
        if (near) out[static_cast<std::size_t>(r)].push_back(e);
      }
    }
    return out;
  }
  // Ghost elements (set_ghost_elements): to every other rank r, this rank's active elements
  // within the buffer of r's box and of one of r's particles' boxes (as refresh_remote's nodes),
  // each with its whole-model number, its nodes' numbers and its face stiffness;
  // their nodes' x and v once per rank. From every other rank, in rank order, the same: the
  // ghost tables are made anew (ghost nodes numbered from topo.n_nodes, elements from
  // topo.n_elems, in the order received: deterministic).
  void exchange_ghosts(const double* x, const double* v, const std::vector<double>& boxes, const std::vector<double>& pboxes,
                      const std::vector<int>& nbox) {
    const int me = comm_.rank(), size = comm_.size();
    const std::size_t S = static_cast<std::size_t>(size);
    std::vector<std::vector<std::int32_t>> eids(S), nids(S);
    std::vector<std::vector<double>> evals(S), nvals(S);
    std::vector<std::int32_t> mark(static_cast<std::size_t>(topo.n_nodes), 0);  // r + 1: listed for rank r
    const std::vector<std::vector<std::int32_t>> send = elements_near_ranks(x, boxes, pboxes, nbox);
    for (int r = 0; r < size; ++r) {
      const std::size_t R = static_cast<std::size_t>(r);
      for (std::int32_t e : send[R]) {
        eids[R].push_back(elem_ids_.global(e));
        const std::int32_t* en = &topo.elem_nodes[4 * static_cast<std::size_t>(e)];
        for (int k = 0; k < 4; ++k) {
          const std::int32_t n = en[k];
          eids[R].push_back(node_ids_.global(n));
          if (mark[static_cast<std::size_t>(n)] == r + 1) continue;
          mark[static_cast<std::size_t>(n)] = r + 1;
          nids[R].push_back(node_ids_.global(n));
          for (const double* src : {x, v})
            for (int d = 0; d < 3; ++d) nvals[R].push_back(src[3 * static_cast<std::size_t>(n) + static_cast<std::size_t>(d)]);
        }
        evals[R].push_back(kface_[static_cast<std::size_t>(e)]);
      }
    }
    const auto in_eids = comm_.alltoallv(eids);
    const auto in_evals = comm_.alltoallv(evals);
    const auto in_nids = comm_.alltoallv(nids);
    const auto in_nvals = comm_.alltoallv(nvals);
    const std::size_t ne = static_cast<std::size_t>(topo.n_elems), nn = static_cast<std::size_t>(topo.n_nodes);
    en_ext_.resize(4 * ne);
    kface_.resize(ne);
    elem_owner_.resize(ne);
    ghost_elem_global_.clear();
    ghost_node_global_.clear();
    xe_.resize(3 * nn);
    ve_.resize(3 * nn);
    std::unordered_map<std::int32_t, std::int32_t> slot;  // ghost node: whole-model number -> number here
    std::size_t n_in = 0, e_in = 0;
    for (int r = 0; r < size; ++r) n_in += in_nids[static_cast<std::size_t>(r)].size(), e_in += in_eids[static_cast<std::size_t>(r)].size() / 5;
    const std::size_t i32 = static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max());
    if (n_in > i32 - nn || e_in > i32 - ne) throw std::runtime_error("contact: too many ghost nodes or elements for 32-bit ids");
    for (int r = 0; r < size; ++r) {
      if (r == me) continue;
      const auto& ni = in_nids[static_cast<std::size_t>(r)];
      const double* b = in_vals_check(in_nvals[static_cast<std::size_t>(r)], 6 * ni.size(), r);
      for (const std::int32_t g : ni) {
        slot[g] = static_cast<std::int32_t>(nn + ghost_node_global_.size());
        ghost_node_global_.push_back(g);
        for (int d = 0; d < 3; ++d) xe_.push_back(*b++);
        for (int d = 0; d < 3; ++d) ve_.push_back(*b++);
      }
    }
    for (int r = 0; r < size; ++r) {
      if (r == me) continue;
      const auto& ei = in_eids[static_cast<std::size_t>(r)];
      if (ei.size() % 5 != 0) throw std::runtime_error("contact: rank " + std::to_string(r) + " sent malformed ghost records");
      const std::size_t n_e = ei.size() / 5;
      const double* b = in_vals_check(in_evals[static_cast<std::size_t>(r)], n_e, r);
      for (std::size_t k = 0; k < n_e; ++k) {
        ghost_elem_global_.push_back(ei[5 * k]);
        for (int a = 1; a < 5; ++a) {
          const auto it = slot.find(ei[5 * k + static_cast<std::size_t>(a)]);
          if (it == slot.end()) throw std::runtime_error("contact: rank " + std::to_string(r) + " sent a ghost element without its nodes");
          en_ext_.push_back(it->second);
        }
        kface_.push_back(*b++);
        elem_owner_.push_back(r);
      }
    }
  }
  const double* in_vals_check(const std::vector<double>& vals, std::size_t expect, int r) const {
    if (vals.size() != expect) throw std::runtime_error("contact: rank " + std::to_string(r) + " sent malformed ghost records");
    return vals.data();
  }
  void elem_box(const double* x, std::int32_t e, double* a) const {
    const Mat34 y = gather(x, e);
    for (int d = 0; d < 3; ++d) {
      a[d] = y.row(d).minCoeff();
      a[3 + d] = y.row(d).maxCoeff();
    }
  }
  // Element e's box comes within the buffer of the box B (lo[3], hi[3]).
  bool near_box(const double* x, std::int32_t e, const double* B) const {
    double a[6];
    elem_box(x, e, a);
    return boxes_near(a, B);
  }
  // Within the buffer, padded by a millionth of it: what is sent to another rank must cover every
  // pair the broad phase lists there (its inflated-box test rounds otherwise); more is harmless.
  bool boxes_near(const double* a, const double* B) const {
    const double pad = params.buffer * (1.0 + 1e-6);
    bool near = true;
    for (int d = 0; d < 3; ++d) near = near && a[d] <= B[3 + d] + pad && a[3 + d] >= B[d] - pad;
    return near;
  }
  std::int32_t particle_of(std::int32_t e) const { return topo.particle[static_cast<std::size_t>(topo.cell_of(e))]; }
  std::ptrdiff_t n_topo_particles() const { return n_particles_; }
  // After a search: the ghost nodes this rank reads, from their owners, every step.
  void build_halo() {
    if (ghosts_) {  // the ghost elements' nodes, asked for by their whole-model numbers
      std::vector<std::vector<std::int32_t>> need(static_cast<std::size_t>(comm_.size())), ask(need.size());
      for (const CandidatePair& p : pairs_)
        for (std::int32_t e : {p.i, p.j})
          if (is_ghost(e))
            for (int k = 0; k < 4; ++k) need[static_cast<std::size_t>(elem_owner_[static_cast<std::size_t>(e)])].push_back(enodes(e)[k]);
      for (std::size_t r = 0; r < need.size(); ++r) {
        std::sort(need[r].begin(), need[r].end());
        need[r].erase(std::unique(need[r].begin(), need[r].end()), need[r].end());
        for (std::int32_t n : need[r]) ask[r].push_back(ghost_node_global_[static_cast<std::size_t>(n - topo.n_nodes)]);
      }
      halo_.build_named(comm_, need, ask, node_ids_);
      return;
    }
    std::vector<std::vector<std::int32_t>> need(static_cast<std::size_t>(comm_.size()));
    for (const CandidatePair& p : pairs_)
      for (std::int32_t e : {p.i, p.j})
        if (!owned(e))
          for (int k = 0; k < 4; ++k) need[static_cast<std::size_t>(elem_owner_[static_cast<std::size_t>(e)])].push_back(topo.elem_nodes[4 * static_cast<std::size_t>(e) + static_cast<std::size_t>(k)]);
    for (auto& n : need) {
      std::sort(n.begin(), n.end());
      n.erase(std::unique(n.begin(), n.end()), n.end());
    }
    halo_.build(comm_, need, node_ids_);
  }
  // The elements a search on this rank looks at: its own, and the others' whose nodes it has just
  // received (refresh_remote: those within the buffer of its own elements' box).
  std::vector<std::int32_t> search_elements(const double* x) const {
    if (!distributed_) return topo.active;
    std::vector<std::int32_t> keep;
    if (ghosts_) {  // its own active elements, then every ghost (all near its particles)
      for (std::int32_t e : topo.active)
        if (owned(e)) keep.push_back(e);
      for (std::ptrdiff_t e = topo.n_elems; e < n_all_elems(); ++e) keep.push_back(static_cast<std::int32_t>(e));
      return keep;
    }
    for (std::int32_t e : topo.active) {
      bool take = owned(e);
      if (!take) {
        take = near_box(x, e, own_box_);
        for (int k = 0; k < 4 && take; ++k) take = fresh_[static_cast<std::size_t>(topo.elem_nodes[4 * static_cast<std::size_t>(e) + static_cast<std::size_t>(k)])] == stamp_;
      }
      if (take) keep.push_back(e);
    }
    return keep;
  }

  void rebuild(const double* x) {
    ++stats.searches;
    // Tet-tet candidates, friction carried by pair key.
    old_pairs_.swap(pairs_);
    old_fric_.swap(fric_);
    old_keys_.swap(keys_);
    old_pair_kt_.swap(pair_kt_);
    old_pair_booked_.swap(pair_booked_);
    old_sep_axis_.swap(sep_axis_);
    old_sep_state_.swap(sep_state_);
    const ElementExclusion ex{&topo};
    const std::vector<std::int32_t> look = search_elements(x);
    pairs_ = bp_.build(x, static_cast<std::size_t>(topo.n_nodes + n_ghost_node_slots()), ghosts_ ? en_ext_.data() : topo.elem_nodes.data(), 4,
                       static_cast<std::size_t>(n_all_elems()), look.data(), look.size(), ex);
    if (distributed_)  // the couples of this rank: an element of its own
      pairs_.erase(std::remove_if(pairs_.begin(), pairs_.end(), [&](const CandidatePair& p) { return !owned(p.i) && !owned(p.j); }), pairs_.end());
    if (ghosts_) order_by_global();
    keep_near_pairs(x);
    list_pair_elems();
    if (ghosts_) match_pairs(old_keys_, keys_, match_);
    else match_pairs(old_pairs_, pairs_, match_);
    fric_.assign(pairs_.size(), FrictionState{});
    used_.assign(old_pairs_.size(), 0);
    for (std::size_t q = 0; q < pairs_.size(); ++q)
      if (match_[q] >= 0) {
        fric_[q] = old_fric_[static_cast<std::size_t>(match_[q])];
        used_[static_cast<std::size_t>(match_[q])] = 1;
      }
    sep_axis_.assign(3 * pairs_.size(), 0.0);  // the axes of the pairs still listed carry over
    sep_state_.assign(pairs_.size(), 0);
    for (std::size_t q = 0; q < pairs_.size(); ++q) {
      const std::size_t o = static_cast<std::size_t>(match_[q]);
      if (match_[q] < 0 || old_sep_state_[o] != 1) continue;
      sep_state_[q] = 1;
      for (int d = 0; d < 3; ++d) sep_axis_[3 * q + d] = old_sep_axis_[3 * o + d];
    }
    for (std::size_t o = 0; o < old_pairs_.size(); ++o)
      if (!used_[o] && old_fric_[o].spring.squaredNorm() > 0.0) {
        // a ghost element's number of the last search may now be another's: its pair's values then
        const double r = release_friction(old_fric_[o], ghosts_ ? old_pair_kt_[o] : kt_pair(old_pairs_[o]));
        if (ghosts_ ? old_pair_booked_[o] != 0 : owned(old_pairs_[o].i)) e_friction_ += r;
      }
    if (ghosts_) {
      pair_kt_.resize(pairs_.size());
      pair_booked_.resize(pairs_.size());
      for (std::size_t q = 0; q < pairs_.size(); ++q) {
        pair_kt_[q] = kt_pair(pairs_[q]);
        pair_booked_[q] = booked(q);
      }
    }
    // Tet-platen candidates: a node closer than the buffer, among ALL contact elements (not only
    // those on a free face). Then U = k int d dV is the integral over the penetrated part of the
    // whole body and stays continuous when a crack exposes elements next to a loaded contact zone
    // (with the active elements only, the energy jumped: docs/contact.md Sect. 3).
    old_ppairs_.swap(ppairs_);
    old_pfric_.swap(pfric_);
    ppairs_.clear();
    pp_begin_.assign(platens.size() + 1, 0);
    for (std::size_t k = 0; k < platens.size(); ++k) {
      pp_begin_[k] = ppairs_.size();
      const Platen& P = platens[k];
      const Eigen::Vector3d p = P.point(u_now_[k]);
      for (std::int32_t e = 0; e < static_cast<std::int32_t>(topo.n_elems); ++e) {
        if (!owned(e)) continue;
        double dmin = std::numeric_limits<double>::infinity();
        const std::int32_t* en = &topo.elem_nodes[4 * static_cast<std::size_t>(e)];
        for (int a = 0; a < 4; ++a) dmin = std::min(dmin, (Eigen::Map<const Eigen::Vector3d>(x + 3 * static_cast<std::size_t>(en[a])) - p).dot(P.normal));
        if (dmin <= params.buffer) ppairs_.push_back(PlatenPair{static_cast<std::int32_t>(k), e});
      }
      platens[k].u_build = u_now_[k];
    }
    pp_begin_[platens.size()] = ppairs_.size();
    pfric_.assign(ppairs_.size(), FrictionState{});
    {
      std::size_t a = 0;
      used_.assign(old_ppairs_.size(), 0);
      for (std::size_t b = 0; b < ppairs_.size(); ++b) {
        while (a < old_ppairs_.size() && old_ppairs_[a] < ppairs_[b]) ++a;
        if (a < old_ppairs_.size() && old_ppairs_[a] == ppairs_[b]) {
          pfric_[b] = old_pfric_[a];
          used_[a] = 1;
        }
      }
      for (std::size_t o = 0; o < old_ppairs_.size(); ++o)
        if (!used_[o] && old_pfric_[o].spring.squaredNorm() > 0.0 && static_cast<std::size_t>(old_ppairs_[o].platen) < platens.size())
          e_friction_ += release_friction(old_pfric_[o], kt_platen(old_ppairs_[o]));
    }
    const std::size_t n_tt = pairs_.size(), n_pp = ppairs_.size();
    const std::size_t n_slots = 8 * n_tt + 4 * n_pp;
    build_dense_gather();
    slot_force_.assign(3 * n_slots, 0.0);
    const std::size_t nq = n_tt + n_pp;
    q_energy_.assign(nq, 0.0);
    q_spring_.assign(nq, 0.0);
    q_diss_.assign(nq, 0.0);
    q_touch_.assign(nq, 0);
    q_exact_.assign(n_tt, 0);
    q_dirty_.assign(nq, 1);  // one full pass: carried springs of couples no longer touching get released
    p_res_.assign(3 * n_pp, 0.0);
    p_normal_.assign(n_pp, 0.0);
    stats.pairs = n_tt;
    if (distributed_) {  // each couple counted by the rank that books it
      stats.pairs = 0;
      for (std::size_t q = 0; q < n_tt; ++q) stats.pairs += booked(q);
    }
    stats.platen_pairs = n_pp;
    stats.active = topo.active.size();
    dirty_ = false;
    if (distributed_) build_halo();
  }

  // Ghost elements: a pair's first element is the one of lower whole-model number, and the
  // pairs run in the order of those numbers, as in one process (the couples of a node add
  // their forces in pair order, and a pair's energies are booked by its first element's rank).
  void order_by_global() {
    const std::size_t n = pairs_.size();
    std::vector<std::pair<CandidatePair, CandidatePair>> kp(n);  // (whole-model numbers, numbers here)
    for (std::size_t q = 0; q < n; ++q) {
      CandidatePair p = pairs_[q];
      std::int32_t gi = elem_global(p.i), gj = elem_global(p.j);
      if (gi > gj) {
        std::swap(gi, gj);
        std::swap(p.i, p.j);
      }
      kp[q] = {CandidatePair{gi, gj}, p};
    }
    std::sort(kp.begin(), kp.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    keys_.resize(n);
    for (std::size_t q = 0; q < n; ++q) {
      keys_[q] = kp[q].first;
      pairs_[q] = kp[q].second;
    }
  }

  // Separation bounds. Until the next search no node moves more than buffer/2 (moved_ is the
  // largest move since the last one), so no distance between two elements shrinks by more than
  // twice that. A pair whose face-plane separation at the search is s0 (tet_face_separation) is
  // apart as long as s0 > 2 moved_ + margin: listed only if s0 <= buffer + margin (the boxes
  // alone list many more), and skipped in the sweep while the bound holds. Skipping is exact:
  // such a pair is one the box and plane tests would reject (no_contact either way).
  void keep_near_pairs(const double* x) {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(pairs_.size());
    std::vector<double> sep(static_cast<std::size_t>(n));
#pragma omp parallel for schedule(static) if (n > 4096)
    for (std::ptrdiff_t q = 0; q < n; ++q) {
      const CandidatePair& p = pairs_[static_cast<std::size_t>(q)];
      const Mat34 a = gather(x, p.i), b = gather(x, p.j);
      double ext = 0.0;
      for (int d = 0; d < 3; ++d)
        ext = std::max({ext, a.row(d).maxCoeff() - a.row(d).minCoeff(), b.row(d).maxCoeff() - b.row(d).minCoeff()});
      const double s0 = tet_face_separation(a, b) - kSeparationMargin * ext;
      sep[static_cast<std::size_t>(q)] = std::isfinite(s0) ? s0 : -std::numeric_limits<double>::infinity();
    }
    std::size_t kept = 0;
    separation_.clear();
    for (std::ptrdiff_t q = 0; q < n; ++q) {
      const double s0 = sep[static_cast<std::size_t>(q)];
      if (s0 > params.buffer) continue;
      if (ghosts_) keys_[kept] = keys_[static_cast<std::size_t>(q)];
      pairs_[kept++] = pairs_[static_cast<std::size_t>(q)];
      separation_.push_back(s0);
    }
    pairs_.resize(kept);
    if (ghosts_) keys_.resize(kept);
  }

  // Node of slot s: slots 8q..8q+7 are tet pair q's (element i's nodes, then j's), then 4 per
  // tet-platen pair.
  std::int32_t slot_node(std::size_t s) const {
    const std::size_t n_tt = pairs_.size();
    if (s < 8 * n_tt) {
      const CandidatePair& p = pairs_[s / 8];
      const std::size_t k = s % 8;
      const std::int32_t n = enodes(k < 4 ? p.i : p.j)[k % 4];
      return n < topo.n_nodes ? n : -1;  // a ghost node: its owner adds the forces on it
    }
    const std::size_t r = (s - 8 * n_tt) / 4, k = (s - 8 * n_tt) % 4;
    return topo.elem_nodes[4 * static_cast<std::size_t>(ppairs_[r].elem) + k];
  }

  // The solver reads the contact forces per node (core/node_force_scatter.hpp): the table has
  // a slot for every node of a candidate couple; the couples in contact add theirs after every
  // narrow phase.
  void build_dense_gather() {
    scatter_.build(topo.n_nodes, 8 * pairs_.size() + 4 * ppairs_.size(), [&](std::size_t s) { return slot_node(s); });
  }
  void scatter_forces() {
    scatter_.clear();
    const std::size_t n_tt = pairs_.size(), nq = q_touch_.size();
    for (std::size_t q = 0; q < nq; ++q) {
      if (!q_touch_[q]) continue;
      const std::size_t first = q < n_tt ? 8 * q : 8 * n_tt + 4 * (q - n_tt), n_slot = q < n_tt ? 8 : 4;
      for (std::size_t s = first; s < first + n_slot; ++s) {
        const std::int32_t n = slot_node(s);
        if (n >= 0) scatter_.add(n, &slot_force_[3 * s]);
      }
    }
  }

  // Once per step, for every active element at x: its bounding box and its four face planes
  // (outward unit normal n_f, offset n_f . x on the face). Most candidate pairs of a sweep do not
  // touch: two boxes, then the face planes with the other element's nodes, reject them for a
  // fraction of tet_tet_contact's cost. Both tests only reject pairs that tet_tet_contact rejects
  // too (its box test with the same comparisons; a node farther than kPlaneMargin x the
  // element's extent outside a face plane has a barycentric far below its touch tolerance), so
  // the results are the same. A flat element's planes are NaN and reject nothing.
  static constexpr double kPlaneMargin = 1e-9;
  void element_bounds(const double* x) {
    box_.resize(6 * static_cast<std::size_t>(n_all_elems()));
    plane_.resize(17 * static_cast<std::size_t>(n_all_elems()));
    // only the elements of candidate pairs are read (an MPI rank's: its own and its ghosts)
    const std::vector<std::int32_t>& list = pair_elems_;
    const std::ptrdiff_t na = static_cast<std::ptrdiff_t>(list.size());
#pragma omp parallel for schedule(static) if (na > 4096)
    for (std::ptrdiff_t k = 0; k < na; ++k) {
      const std::int32_t e = list[static_cast<std::size_t>(k)];
      const Mat34 y = gather(x, e);
      double* b = &box_[6 * static_cast<std::size_t>(e)];
      double extent = 0.0;
      for (int d = 0; d < 3; ++d) {
        b[d] = y.row(d).minCoeff();
        b[3 + d] = y.row(d).maxCoeff();
        extent = std::max(extent, b[3 + d] - b[d]);
      }
      double* pl = &plane_[17 * static_cast<std::size_t>(e)];
      for (int f = 0; f < 4; ++f) {
        const Eigen::Vector3d a = y.col((f + 1) % 4), u = y.col((f + 2) % 4) - a, w = y.col((f + 3) % 4) - a;
        Eigen::Vector3d n = u.cross(w);
        n /= n.norm();  // NaN for a flat face: its tests are false
        if (n.dot(y.col(f) - a) > 0.0) n = -n;
        pl[4 * f] = n.x();
        pl[4 * f + 1] = n.y();
        pl[4 * f + 2] = n.z();
        pl[4 * f + 3] = n.dot(a);
      }
      pl[16] = kPlaneMargin * extent;
    }
  }
  bool boxes_apart(std::int32_t i, std::int32_t j) const {
    const double* a = &box_[6 * static_cast<std::size_t>(i)];
    const double* b = &box_[6 * static_cast<std::size_t>(j)];
    for (int d = 0; d < 3; ++d)
      if (!(a[3 + d] > b[d] && b[3 + d] > a[d])) return true;
    return false;
  }
  /// Pair q's nodes apart along its separating axis by more than the plane margin of its elements
  /// (a node that far outside a separating plane has barycentrics far below the touch tolerances
  /// of tet_tet_contact, as for outside_a_face): no contact, the exact test would find none.
  bool apart_along_axis(std::size_t q, const CandidatePair& p, const Mat34& xa, const Mat34& xb) const {
    if (sep_state_[q] != 1) return false;
    const double n0 = sep_axis_[3 * q], n1 = sep_axis_[3 * q + 1], n2 = sep_axis_[3 * q + 2];
    double amax = -std::numeric_limits<double>::infinity(), bmin = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 4; ++k) {
      amax = std::max(amax, n0 * xa(0, k) + n1 * xa(1, k) + n2 * xa(2, k));
      bmin = std::min(bmin, n0 * xb(0, k) + n1 * xb(1, k) + n2 * xb(2, k));
    }
    return bmin - amax > pair_margin(p);
  }
  /// The larger plane margin of the pair's two elements (element_bounds) [m].
  double pair_margin(const CandidatePair& p) const {
    return std::max(plane_[17 * static_cast<std::size_t>(p.i) + 16], plane_[17 * static_cast<std::size_t>(p.j) + 16]);
  }
  /// After an exact test without contact: the widest separating axis, kept if its gap is twice
  /// the margin (else none is sought until the pair touches or the next search).
  void seek_axis(std::size_t q, const CandidatePair& p, const Mat34& xa, const Mat34& xb) {
    Eigen::Vector3d n;
    const double gap = tet_separating_axis(xa, xb, n);
    if (!(gap > 2.0 * pair_margin(p))) {
      sep_state_[q] = 2;
      return;
    }
    sep_state_[q] = 1;
    for (int d = 0; d < 3; ++d) sep_axis_[3 * q + d] = n[d];
  }
  /// All four nodes of y outside one face plane of element e (by more than its margin).
  bool outside_a_face(std::int32_t e, const Mat34& y) const {
    const double* pl = &plane_[17 * static_cast<std::size_t>(e)];
    for (int f = 0; f < 4; ++f) {
      const double* P = pl + 4 * f;
      bool all = true;
      for (int k = 0; k < 4 && all; ++k) all = P[0] * y(0, k) + P[1] * y(1, k) + P[2] * y(2, k) - P[3] > pl[16];
      if (all) return true;
    }
    return false;
  }

  // The couples new in this search's list (no match in the old one) that touch at once: their
  // penalty energy is the overlap they brought (Stats::entry_energy). In pair order: deterministic.
  void book_entries() {
    for (std::size_t q = 0; q < pairs_.size(); ++q)
      if (match_[q] < 0 && q_touch_[q] && booked(q)) {
        stats.entry_energy += q_energy_[q];
        stats.entry_energy_max = std::max(stats.entry_energy_max, q_energy_[q]);
        ++stats.entries_touching;
      }
  }

  void narrow_phase(const double* x, const double* v, double dt) {
    const std::ptrdiff_t n_tt = static_cast<std::ptrdiff_t>(pairs_.size());
    const std::ptrdiff_t nq = n_tt + static_cast<std::ptrdiff_t>(ppairs_.size());
    std::size_t degenerate = 0, exact = 0;
    skip_ = separation_.size() == pairs_.size();  // none (a checkpoint of a migration's step): every pair tested, the same result
    element_bounds(x);
#pragma omp parallel for schedule(dynamic, 256) reduction(+ : degenerate, exact) if (nq > 64)
    for (std::ptrdiff_t q = 0; q < nq; ++q) {
      if (q < n_tt) {
        const int r = tet_pair(x, v, dt, static_cast<std::size_t>(q));  // bit 0: degenerate, bit 1: exact test run
        degenerate += static_cast<std::size_t>(r & 1);
        exact += static_cast<std::size_t>(r >> 1);
      } else {
        platen_pair(x, v, dt, static_cast<std::size_t>(q - n_tt), static_cast<std::size_t>(q));
      }
    }
    stats.degenerate += degenerate;
    exact_tests_ += exact;
    scatter_forces();
  }

  // No contact for couple q: release its spring, clear its slots and values. A couple that was
  // already idle writes nothing (most candidates, every step): no stores, hence no cache-line
  // sharing between threads working on neighbouring pairs.
  void no_contact(std::size_t q, FrictionState& fs, double kt, double* slots, int n_slot_values) {
    if (!q_dirty_[q]) return;  // idle since the last step: all values zero, spring released
    q_diss_[q] = fs.spring.squaredNorm() > 0.0 ? release_friction(fs, kt) : 0.0;
    fs.normal.setZero();
    q_energy_[q] = q_spring_[q] = 0.0;
    q_touch_[q] = 0;
    for (int k = 0; k < n_slot_values; ++k) slots[k] = 0.0;
    q_dirty_[q] = q_diss_[q] != 0.0 ? 1 : 0;  // a released spring is booked this step: clear it the next
  }

  int tet_pair(const double* x, const double* v, double dt, std::size_t q) {
    const CandidatePair& p = pairs_[q];
    double* slots = &slot_force_[24 * q];
    FrictionState& fs = fric_[q];
    if ((skip_ && separation_[q] > 2.0 * moved_) || boxes_apart(p.i, p.j)) {
      no_contact(q, fs, kt_pair(p), slots, 24);
      if (q_exact_[q]) q_exact_[q] = 0;  // a store only when it changes (no cache-line sharing between threads)
      return 0;
    }
    const Mat34 xa = gather(x, p.i), xb = gather(x, p.j);
    if (apart_along_axis(q, p, xa, xb) || outside_a_face(p.i, xb) || outside_a_face(p.j, xa)) {
      no_contact(q, fs, kt_pair(p), slots, 24);
      if (q_exact_[q]) q_exact_[q] = 0;
      return 0;
    }
    if (!q_exact_[q]) q_exact_[q] = 1;
    const TetPairResult r = tet_tet_contact(xa, xb, params.eps_p);
    if (!r.in_contact || r.degenerate) {
      no_contact(q, fs, kt_pair(p), slots, 24);
      if (!r.degenerate && sep_state_[q] != 2) seek_axis(q, p, xa, xb);
      return r.degenerate ? 3 : 2;
    }
    if (sep_state_[q]) sep_state_[q] = 0;
    Mat34 fa = r.f_a, fb = r.f_b;
    const double mu = params.mu(pair_type(p));
    double diss = 0.0, spring = 0.0;
    if (mu > 0.0 && r.normal_force > 0.0) {
      const Eigen::Vector4d wa = tet_barycentric(xa, r.contact_point), wb = tet_barycentric(xb, r.contact_point);
      const Eigen::Vector3d du = dt * (point_velocity(v, p.j, wb) - point_velocity(v, p.i, wa));
      const FrictionStep st = coulomb_friction_step(fs, r.normal_force, r.normal, du, mu, kt_pair(p));
      for (int k = 0; k < 4; ++k) {
        fb.col(k) += wb[k] * st.force;
        fa.col(k) -= wa[k] * st.force;
      }
      diss = st.dissipation;
      spring = st.spring_energy;
    } else if (fs.spring.squaredNorm() > 0.0) {
      diss = release_friction(fs, kt_pair(p));
    }
    for (int k = 0; k < 4; ++k)
      for (int d = 0; d < 3; ++d) {
        slots[3 * k + d] = fa(d, k);
        slots[12 + 3 * k + d] = fb(d, k);
      }
    q_dirty_[q] = 1;
    q_touch_[q] = 1;
    q_energy_[q] = r.energy;
    q_spring_[q] = spring;
    q_diss_[q] = diss;
    return 2;
  }

  void platen_pair(const double* x, const double* v, double dt, std::size_t r_idx, std::size_t q) {
    const PlatenPair& pp = ppairs_[r_idx];
    const Platen& P = platens[static_cast<std::size_t>(pp.platen)];
    double* slots = &slot_force_[3 * (8 * pairs_.size() + 4 * r_idx)];
    FrictionState& fs = pfric_[r_idx];
    const Mat34 xe = gather(x, pp.elem);
    const PlaneContactResult r = tet_plane_contact(xe, P.point(u_now_[static_cast<std::size_t>(pp.platen)]), P.normal, P.penalty);
    double* res = &p_res_[3 * r_idx];
    if (!r.in_contact || r.degenerate) {
      if (q_dirty_[q]) {
        res[0] = res[1] = res[2] = 0.0;
        p_normal_[r_idx] = 0.0;
      }
      no_contact(q, fs, kt_platen(pp), slots, 12);
      return;
    }
    Mat34 f = r.f;
    Eigen::Vector3d F = r.force;
    const double mu = params.mu(ContactPairType::ParticlePlaten);
    double diss = 0.0, spring = 0.0;
    if (mu > 0.0 && r.normal_force > 0.0) {
      const Eigen::Vector4d w = tet_barycentric(xe, r.contact_point);
      // a = the platen, b = the tet
      const Eigen::Vector3d du = dt * point_velocity(v, pp.elem, w) - du_platen_[static_cast<std::size_t>(pp.platen)];
      const FrictionStep st = coulomb_friction_step(fs, r.normal_force, r.normal, du, mu, kt_platen(pp));
      for (int k = 0; k < 4; ++k) f.col(k) += w[k] * st.force;
      F += st.force;
      diss = st.dissipation;
      spring = st.spring_energy;
    } else if (fs.spring.squaredNorm() > 0.0) {
      diss = release_friction(fs, kt_platen(pp));
    }
    for (int k = 0; k < 4; ++k)
      for (int d = 0; d < 3; ++d) slots[3 * k + d] = f(d, k);
    res[0] = F[0];
    res[1] = F[1];
    res[2] = F[2];
    p_normal_[r_idx] = r.normal_force;
    q_dirty_[q] = 1;
    q_touch_[q] = 1;
    q_energy_[q] = r.energy;
    q_spring_[q] = spring;
    q_diss_[q] = diss;
  }
};

}  // namespace contact
}  // namespace fdem
