// fdem::solver::ExplicitSolver — the explicit time loop of Eq. (1), M a = F_ext - F_int + F_c,
// with lumped M, by central differences in leapfrog form: the state is (x_n, v_{n-1/2}) and
//   a_n = M^-1 (f_load + f_terms(x_n) - f_bulk(x_n)) - c v_{n-1/2},
//   v_{n+1/2} = v_{n-1/2} + dt a_n,  x_{n+1} = x_n + dt v_{n+1/2}.
// The bulk is one or more blocks of tets (bulk::Elements, a material each); every other physics
// is a force term (core/term.hpp), computed once per step at x_n in installation order, before
// the bulk sweep. Also: prescribed velocities per dof (reactions and their work), constant nodal
// loads (gravity), mass-proportional damping and the blocks' bulk viscosity.
// Energies (Eq. 17): W, E_s, E_k, E_d, E_f and damping, W + E_0 = E_s + E_k + E_d + E_f + E_damp
// (checked by the caller). Units: SI.
// Calling rule: add_term() before initialise(); sync() evaluates forces and reactions at the
// current state for output without computing a term twice in one step.
// Errors: set-up throws std::invalid_argument; advance() throws std::runtime_error naming the
// problem if an element inverts or the state becomes non-finite.
// Threads: OpenMP inside the sweeps; results bitwise the same for any thread count.
// Doc: docs/architecture.md#one-step, docs/theory.md Sect. 4-5.
#pragma once
#include <chrono>
#include <cmath>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "fdem/bulk/elements.hpp"
#include "fdem/core/deterministic_sum.hpp"
#include "fdem/core/term.hpp"

namespace fdem::solver {

struct EnergyTerms {
  double work = 0.0;      // W: external work done on the system since initialise()
  double strain = 0.0;    // E_s: bulk strain energy + the energy stored by the terms
  double kinetic = 0.0;   // E_k (full-step velocities)
  double damping = 0.0;   // mass-proportional damping + bulk viscosity dissipation
  double fracture = 0.0;  // E_d: the terms' fracture dissipation (since construction)
  double friction = 0.0;  // E_f: the terms' friction dissipation (since construction)
  double initial = 0.0;   // E_0 = E_s + E_k + E_d + E_f at initialise()
  std::vector<core::TermEnergy> terms;  // [term], in installation order
};

class ExplicitSolver {
 public:
  std::vector<bulk::Elements> blocks;                  // the bulk, one block per material
  std::vector<std::shared_ptr<core::ForceTerm>> terms;  // in installation (= compute) order
  std::vector<double> term_seconds;  ///< wall time in each term's compute [s] (diagnostics, not saved)
  std::vector<double> mass, inv_mass;  // [node]
  std::vector<double> x;               // [node*3] positions x_n
  std::vector<double> v_half;          // [node*3] v_{n-1/2}
  std::vector<double> f_int;           // [node*3] f_bulk - f_terms at x_n after sync() (a fused step writes only prescribed dofs)
  std::vector<double> f_load;          // [node*3] constant nodal loads (gravity included)
  double dt = 0.0, time = 0.0;
  std::int64_t steps_done = 0;
  double mass_damping = 0.0;  // c in F_d = -c M v [1/s]

  // Prescribed velocities (per dof) and their support reactions R = f_int - f_load + c m v.
  std::vector<std::int64_t> pdofs;
  std::vector<double> pvel, reaction;
  std::vector<std::uint8_t> fixed;  // [dof] 1 if prescribed
  std::vector<double> v_fixed;      // [dof] the prescribed velocity (read only where fixed)

  ExplicitSolver(std::vector<bulk::Elements> b, const double* mass_, const double* x0) : blocks(std::move(b)) {
    if (blocks.empty()) throw std::invalid_argument("solver: no bulk block");
    const std::ptrdiff_t n = blocks.front().n_nodes;
    for (const auto& blk : blocks)
      if (blk.n_nodes != n) throw std::invalid_argument("solver: the bulk blocks were built for different node counts");
    mass.assign(mass_, mass_ + n);
    inv_mass.resize(static_cast<std::size_t>(n));
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      if (!(mass[i] > 0.0) || !std::isfinite(mass[i])) throw std::invalid_argument("solver: nodal mass of node " + std::to_string(i) + " is not positive (" + std::to_string(mass[i]) + ")");
      inv_mass[i] = 1.0 / mass[i];
    }
    x.assign(x0, x0 + 3 * n);
    x_ref_load = x;
    v_half.assign(3 * n, 0.0);
    f_int.assign(3 * n, 0.0);
    f_load.assign(3 * n, 0.0);
    fixed.assign(3 * n, 0);
    v_fixed.assign(3 * n, 0.0);
    work_buffer.assign(n, 0.0);
    node_roles();
  }

  std::ptrdiff_t n_nodes() const { return static_cast<std::ptrdiff_t>(mass.size()); }
  std::ptrdiff_t n_dofs() const { return 3 * n_nodes(); }
  bool fused() const { return fused_; }
  const std::vector<std::ptrdiff_t>& free_nodes() const { return free_nodes_; }

  // MPI ranks (docs/parallel.md): which nodes this rank advances. 1 = its own (its particles'),
  // 2 = shared (advanced alike by every rank: a membrane), 0 = another rank's (neither moved nor
  // counted here; the bulk blocks hold this rank's cells only). The energies of the shared nodes
  // (E_k, load and support work) are booked by one rank (book_shared), so that the sums over the
  // ranks count them once. Before initialise().
  void set_owned_nodes(const std::uint8_t* owned, bool book_shared) {
    owned_.assign(owned, owned + n_nodes());
    for (std::uint8_t o : owned_)
      if (o > 2) throw std::invalid_argument("solver: owned node flags are 0 (another rank's), 1 (own) or 2 (shared)");
    book_shared_ = book_shared;
    node_roles();
  }
  /// A migration of particles between the MPI ranks (docs/parallel.md, "Migration"): this rank's
  /// bulk becomes the blocks b (the cells of its particles now), it advances the nodes `owned`
  /// (flags as set_owned_nodes), and every node's state is the whole model's, x_all, v_all and
  /// xref_all (x_n, v_{n-1/2} and the reference of the load work, [node][3], gathered from the
  /// ranks that advanced them). Only between steps, before this step's terms have computed: the
  /// forces of x_n are then computed once, on the new ranks. The terms are redistributed by the
  /// caller (replace_term for a term that is a new object).
  /// before_load: a checkpoint's state replaces everything next (a restore onto the ranks it was
  /// written on): the layout only, at any point.
  void redistribute(std::vector<bulk::Elements> b, const std::uint8_t* owned, bool book_shared, const double* x_all,
                    const double* v_all, const double* xref_all, bool before_load = false) {
    if (terms_current && !before_load) throw std::logic_error("solver: a migration must come before this step's forces are computed");
    if (b.empty()) throw std::invalid_argument("solver: no bulk block");
    for (const auto& blk : b)
      if (blk.n_nodes != n_nodes()) throw std::invalid_argument("solver: a bulk block of another node count");
    blocks = std::move(b);
    x.assign(x_all, x_all + n_dofs());
    v_half.assign(v_all, v_all + n_dofs());
    x_ref_load.assign(xref_all, xref_all + n_dofs());
    forces_current = false;
    set_owned_nodes(owned, book_shared);
  }
  /// Replaces term k by t (the same physics on this rank's share after a migration).
  void replace_term(std::size_t k, std::shared_ptr<core::ForceTerm> t) {
    if (k >= terms.size() || !t) throw std::invalid_argument("solver: no term " + std::to_string(k) + " to replace");
    if (t->term_nodes() != n_nodes()) throw std::invalid_argument("solver: the replacement term has another node count");
    terms[k] = std::move(t);
    terms_current = false;
    forces_current = false;
  }
  bool terms_computed() const { return terms_current; }  ///< this step's terms have computed (a sync)
  std::vector<double>& load_reference() { return x_ref_load; }  ///< [node*3] x_ref of the load work
  /// Term k's energies count with this weight in energies() (0 on all ranks but one for a term
  /// every rank computes alike). Default 1.
  void set_term_weight(std::size_t k, double w) {
    if (k >= terms.size()) throw std::invalid_argument("solver: no term " + std::to_string(k));
    term_weight_.resize(terms.size(), 1.0);
    term_weight_[k] = w;
  }
  bool owns(std::ptrdiff_t n) const { return owned_.empty() || owned_[static_cast<std::size_t>(n)]; }
  /// Node n's energies are booked here.
  bool books(std::ptrdiff_t n) const {
    if (owned_.empty()) return true;
    const std::uint8_t o = owned_[static_cast<std::size_t>(n)];
    return o == 1 || (o == 2 && book_shared_);
  }
  double term_weight(std::size_t k) const { return k < term_weight_.size() ? term_weight_[k] : 1.0; }

  // Installs a force term (before initialise()); its forces join from the next evaluation.
  void add_term(std::shared_ptr<core::ForceTerm> t) {
    if (!t) throw std::invalid_argument("solver: empty term");
    if (t->term_nodes() != n_nodes())
      throw std::invalid_argument(std::string("solver: the ") + t->name() + " term was built for " + std::to_string(t->term_nodes()) + " nodes, the solver has " + std::to_string(n_nodes()));
    if (!t->on_bulk_nodes()) {  // its forces join only the nodes of no bulk cell: it must have none on a bulk node
      const core::GatherView g = t->forces();
      for (const auto& blk : blocks)
        for (auto c : blk.cell_nodes)
          if (g.table && c < g.table->n_nodes() && g.table->has_slots(c))
            throw std::invalid_argument(std::string("solver: the ") + t->name() + " term acts on node " + std::to_string(c) +
                                        " of a bulk cell but declares on_bulk_nodes() = false");
    }
    terms.push_back(std::move(t));
    terms_current = false;
    forces_current = false;
  }

  // Evaluates f_int(x_n) and the reactions at the current state. Positions and velocities do
  // not change; the terms are computed at x_n if this step's compute has not run yet (it then
  // is this step's: advance() does not repeat it).
  void sync() {
    if (forces_current) return;
    compute_terms();
    gather_forces();
    update_reactions();
    forces_current = true;
  }

  // Full-step velocities v_n = v_{n-1/2} + dt/2 a_n (prescribed dofs: their velocity).
  std::vector<double> velocity() {
    sync();
    std::vector<double> v(v_half.size());
    for (std::ptrdiff_t n = 0; n < n_nodes(); ++n)
      for (int i = 0; i < 3; ++i) {
        const std::ptrdiff_t d = 3 * n + i;
        v[d] = v_half[d] + 0.5 * dt * ((f_load[d] - f_int[d]) * inv_mass[n] - mass_damping * v_half[d]);
      }
    for (std::size_t k = 0; k < pdofs.size(); ++k) v[pdofs[k]] = pvel[k];
    return v;
  }

  // Replaces the constant nodal loads. The work of the previous loads is banked first, so W
  // stays exact: for constant loads W = f . (x - x_ref).
  void set_loads(const double* f) {
    const std::vector<double> v = velocity();
    bank_load_work();
    f_load.assign(f, f + n_dofs());
    set_full_step_velocity(v);
  }

  // Replaces the prescribed dofs and their velocities. A jump of a prescribed velocity is an
  // impulse whose work, 1/2 m (v_new^2 - v_old^2), joins W.
  void set_prescribed(const std::int64_t* dofs, const double* vel, std::ptrdiff_t n) {
    std::vector<double> v = velocity();
    close_reaction_interval();
    for (auto d : pdofs) fixed[d] = 0;
    pdofs.assign(dofs, dofs + n);
    pvel.assign(vel, vel + n);
    reaction.assign(static_cast<std::size_t>(n), 0.0);
    for (std::ptrdiff_t k = 0; k < n; ++k) {
      const std::int64_t d = pdofs[k];
      if (d < 0 || d >= n_dofs()) throw std::invalid_argument("prescribed dof " + std::to_string(d) + " out of range");
      if (!std::isfinite(pvel[k])) throw std::invalid_argument("prescribed velocity of dof " + std::to_string(d) + " is not finite");
      if (books(d / 3)) impulse_work += 0.5 * mass[d / 3] * (pvel[k] * pvel[k] - v[d] * v[d]);
      v[d] = pvel[k];
      fixed[d] = 1;
      v_fixed[d] = pvel[k];
    }
    update_reactions();
    set_full_step_velocity(v);
  }

  // Sets the full-step velocities of the free dofs (initial conditions).
  void set_velocity(const double* v0) {
    sync();
    set_full_step_velocity(std::vector<double>(v0, v0 + n_dofs()));
  }

  // Call once after set-up. The state now (positions and all velocities, prescribed ones
  // included) is the initial state: E0 = E_s + E_k + E_d + E_f, W = 0.
  void initialise() {
    const std::vector<double> v = velocity();
    set_full_step_velocity(v);
    initial_energy = kinetic_energy() + bulk_strain_energy();
    for (std::size_t k = 0; k < terms.size(); ++k) {
      const core::TermEnergy e = terms[k]->energy();
      initial_energy += term_weight(k) * (e.stored + e.fracture + e.friction);
    }
    for (const auto& t : terms) t->begin(step_state());
    impulse_work = reaction_work = banked_load_work = damping_dissipation = 0.0;
    interval_open = false;
    x_ref_load = x;
  }

  // Advances n steps; stops with an exception naming the problem if an element inverts or the
  // state becomes non-finite.
  void advance(std::int64_t n) {
    const bool damp = mass_damping > 0.0;
    for (std::int64_t s = 0; s < n; ++s) {
      // Damping dissipation of the step is the work of the damping forces (evaluated with
      // v_{n-1/2}) along the actual motion dt v_{n+1/2}.
      compute_terms();  // term forces at x_n, before the bulk sweep moves the nodes
      if (fused_) {
        for (auto& blk : blocks) {
          const std::ptrdiff_t bad = fused_step(blk);
          if (bad >= 0) throw_inverted(bad);
        }
        if (!free_nodes_.empty()) update_free_nodes();
      } else {
        gather_forces();
        update_dofs();
        for (auto& blk : blocks)
          if (!blk.viscosity.empty()) blk.viscous_dissipation(v_half.data(), dt);
      }
      for (auto& blk : blocks)
        if (!blk.viscosity.empty() || damp) damping_dissipation += core::deterministic_sum(blk.cell_dissipation.data(), blk.n_cells);
      if (damp && !fused_) damping_dissipation += core::deterministic_sum(work_buffer.data(), n_nodes());
      if (damp && fused_ && !free_nodes_.empty())
        damping_dissipation += core::deterministic_sum(free_dissipation_.data(), static_cast<std::ptrdiff_t>(free_nodes_.size()));
      // Supports: R_n, trapezoidal work (R_{n-1} + R_n)/2 v dt over the interval that closes now,
      // and the first half R_n v dt/2 of the one that opens.
      update_reactions();
      double w = 0.0;
      for (std::size_t k = 0; k < pdofs.size(); ++k)
        if (books(pdofs[k] / 3)) w += 0.5 * dt * reaction[k] * pvel[k];
      reaction_work += interval_open ? 2.0 * w : w;
      interval_open = true;
      forces_current = false;
      terms_current = false;
      time += dt;
      ++steps_done;
    }
    for (std::ptrdiff_t d = 0; d < n_dofs(); ++d)
      if (!std::isfinite(x[d]) || !std::isfinite(v_half[d])) throw std::runtime_error("the state became non-finite (NaN/inf) at node " + std::to_string(d / 3) + " by step " + std::to_string(steps_done) + ": the time step is above the stability limit or the loading is too violent");
  }

  double kinetic_energy() {
    const std::vector<double> v = velocity();
    const std::ptrdiff_t n = n_nodes();
#pragma omp parallel for schedule(static)
    for (std::ptrdiff_t i = 0; i < n; ++i) work_buffer[i] = books(i) ? 0.5 * mass[i] * (v[3 * i] * v[3 * i] + v[3 * i + 1] * v[3 * i + 1] + v[3 * i + 2] * v[3 * i + 2]) : 0.0;
    return core::deterministic_sum(work_buffer.data(), n);
  }

  double bulk_strain_energy() {
    double e = 0.0;
    for (auto& blk : blocks) e += blk.strain_energy(x.data());
    return e;
  }

  EnergyTerms energies() {
    EnergyTerms e;
    sync();
    e.work = load_work() + reaction_work + impulse_work + open_interval_work();
    e.strain = bulk_strain_energy();
    for (std::size_t k = 0; k < terms.size(); ++k) {
      const core::TermEnergy te = terms[k]->energy();
      const double w = term_weight(k);  // 1, or 0/1 for a term every rank computes alike
      e.strain += w * te.stored;
      e.fracture += w * te.fracture;
      e.friction += w * te.friction;
      e.work += w * te.work;
      e.terms.push_back(te);
    }
    e.kinetic = kinetic_energy();
    e.damping = damping_dissipation;
    e.initial = initial_energy;
    return e;
  }

  double load_work() const {
    double w = banked_load_work;
    for (std::ptrdiff_t d = 0; d < n_dofs(); ++d)
      if (books(d / 3)) w += f_load[d] * (x[d] - x_ref_load[d]);
    return w;
  }

  // The reactions at the current state (R = f_int - f_load on each prescribed dof).
  const std::vector<double>& reactions() {
    sync();
    return reaction;
  }

  core::StepState step_state() const { return {x.data(), v_half.data(), time, dt, steps_done}; }

  // Checkpoints: the state of the loop and of every term, in installation order (the bulk
  // blocks have no history). A solver built the same way and loaded continues bitwise
  // identically (docs/triaxial.md, "Checkpoints").
  void save(core::Archive& a) const {
    a.tag("solver", n_nodes());
    a.tag("terms", static_cast<std::int64_t>(terms.size()));
    a.put(x);
    a.put(v_half);
    a.put(f_int);
    a.put(f_load);
    a.put(x_ref_load);
    for (double v : {dt, time, mass_damping, banked_load_work, reaction_work, impulse_work, damping_dissipation, initial_energy}) a.put(v);
    a.put(steps_done);
    a.put(pdofs);
    a.put(pvel);
    a.put(reaction);
    a.put(fixed);
    a.put(v_fixed);
    a.put(forces_current);
    a.put(terms_current);
    a.put(interval_open);
    for (const auto& t : terms) t->save(a);
  }
  void load(core::Archive& a) {
    a.expect("solver", n_nodes());
    a.expect("terms", static_cast<std::int64_t>(terms.size()));
    a.get(x);
    a.get(v_half);
    a.get(f_int);
    a.get(f_load);
    a.get(x_ref_load);
    for (double* v : {&dt, &time, &mass_damping, &banked_load_work, &reaction_work, &impulse_work, &damping_dissipation, &initial_energy}) a.get(*v);
    a.get(steps_done);
    a.get(pdofs);
    a.get(pvel);
    a.get(reaction);
    a.get(fixed);
    a.get(v_fixed);
    a.get(forces_current);
    a.get(terms_current);
    a.get(interval_open);
    for (const auto& t : terms) t->load(a);
    if (!a.done()) throw std::invalid_argument("checkpoint: more state than this model has (another model?)");
    refresh_views();
  }

 private:
  bool fused_ = false;
  // Fused sweeps need every node in at most one bulk cell; nodes in none (a membrane) are swept
  // apart, those of them this rank advances.
  void node_roles() {
    const std::ptrdiff_t n = n_nodes();
    std::vector<std::int32_t> count(static_cast<std::size_t>(n), 0);
    for (const auto& blk : blocks)
      for (auto c : blk.cell_nodes) ++count[static_cast<std::size_t>(c)];
    fused_ = true;
    free_nodes_.clear();
    for (std::ptrdiff_t i = 0; i < n; ++i) {
      fused_ = fused_ && count[static_cast<std::size_t>(i)] <= 1;
      if (count[static_cast<std::size_t>(i)] == 0 && owns(i)) free_nodes_.push_back(i);
    }
    free_dissipation_.assign(free_nodes_.size(), 0.0);
  }
  std::vector<std::ptrdiff_t> free_nodes_;  // nodes of no bulk cell (swept after the blocks)
  std::vector<std::uint8_t> owned_;         // [node] 0 another rank's, 1 own, 2 shared (empty: all own)
  bool book_shared_ = true;                 // this rank books the shared nodes' energies
  std::vector<double> term_weight_;         // [term] weight of its energies (empty: all 1)
  std::vector<double> free_dissipation_;    // [free node] mass-damping dissipation of the step
  std::vector<core::GatherView> views_, sweep_views_;  // the terms' forces (all / on bulk nodes)
  std::vector<double> x_ref_load, work_buffer;
  double banked_load_work = 0.0, reaction_work = 0.0, impulse_work = 0.0;
  double damping_dissipation = 0.0, initial_energy = 0.0;
  bool forces_current = false;  // f_int and reactions are those of the current x
  bool terms_current = false;   // the terms' compute at the current x has run
  bool interval_open = false;   // the support-work interval ending at the current step is open

  // The terms at the current state (x_n, v_{n-1/2}), once per step, and their force views.
  void compute_terms() {
    if (terms_current) return;
    const core::StepState st = step_state();
    term_seconds.resize(terms.size(), 0.0);
    for (std::size_t k = 0; k < terms.size(); ++k) {  // wall time per term: the run's cost split (not state)
      const auto t0 = std::chrono::steady_clock::now();
      terms[k]->compute(st);
      term_seconds[k] += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
    refresh_views();
    terms_current = true;
  }

  void refresh_views() {
    views_.clear();
    sweep_views_.clear();
    for (const auto& t : terms) {
      views_.push_back(t->forces());
      if (t->on_bulk_nodes()) sweep_views_.push_back(views_.back());
    }
    raw_sweep_ = RawViews(sweep_views_);
    raw_all_ = RawViews(views_);
  }

  bool any_viscosity() const {
    for (const auto& blk : blocks)
      if (!blk.viscosity.empty()) return true;
    return false;
  }

  // f_int = f_bulk - f_terms at every node (the terms at x_n must have been computed).
  void gather_forces() {
    for (std::size_t b = 0; b < blocks.size(); ++b) {
      bulk::Elements& blk = blocks[b];
      const double* vv = blk.viscosity.empty() ? nullptr : v_half.data();
      const std::ptrdiff_t bad = b == 0 ? blk.internal_force(x.data(), vv, f_int.data()) : blk.add_internal_force(x.data(), vv, f_int.data());
      if (bad >= 0) throw_inverted(bad);
    }
    if (blocks.size() == 1 && blocks.front().nodes_unique && !free_nodes_.empty())
      for (std::ptrdiff_t n : free_nodes_)  // not written by a direct-store sweep
        for (int i = 0; i < 3; ++i) f_int[3 * n + i] = 0.0;
    for (const core::GatherView& g : views_) g.table->add_forces(g.force, f_int.data(), -g.scale);
  }

  // Raw pointers of the terms' gather tables, for the per-node loop of the sweeps.
  struct alignas(64) RawViews {  // its own cache lines: read by every thread in the sweep
    static constexpr int kMax = 8;
    int n = 0;
    const std::int64_t* ptr[kMax];
    const std::int64_t* code[kMax];
    const double* force[kMax];
    double scale[kMax];
    RawViews() = default;
    explicit RawViews(const std::vector<core::GatherView>& v) {
      if (v.size() > static_cast<std::size_t>(kMax)) throw std::runtime_error("solver: more than 8 force terms on the bulk nodes");
      for (const core::GatherView& g : v) {
        ptr[n] = g.table->ptr.data();
        code[n] = g.table->code.data();
        force[n] = g.force;
        scale[n] = g.scale;
        ++n;
      }
    }
    // fi -= scale_k (sum of the slots of node nd of term k), term by term in order (see SlotGather).
    void subtract(std::ptrdiff_t nd, double* fi) const {
      static constexpr double sign[2] = {-1.0, 1.0};
      for (int k = 0; k < n; ++k) {
        const std::int64_t* c = code[k];
        const double* fk = force[k];
        double g0 = 0.0, g1 = 0.0, g2 = 0.0;
        for (std::int64_t j = ptr[k][nd], e = ptr[k][nd + 1]; j < e; ++j) {
          const double* f = fk + (c[j] >> 1);
          const double sg = sign[c[j] & 1];
          g0 += sg * f[0];
          g1 += sg * f[1];
          g2 += sg * f[2];
        }
        fi[0] = fi[0] - scale[k] * g0;
        fi[1] = fi[1] - scale[k] * g1;
        fi[2] = fi[2] - scale[k] * g2;
      }
    }
  };

  // The broken-layout step: each tet's forces at x_n (plus the term forces gathered at its
  // nodes) update its own nodes at once.
  struct LeapfrogSink {
    ExplicitSolver* s;
    bulk::Elements* blk;
    const RawViews* views;
    template <int NN>
    void operator()(std::ptrdiff_t cell, const std::int32_t* cn, const double* fe, const double* fv) const {
      const double dt = s->dt, c = s->mass_damping;
      double diss = 0.0;  // dt (f_visc + c m v_old) . v_new over the cell's nodes
      double* __restrict f = s->f_int.data();
      double* __restrict v = s->v_half.data();
      double* __restrict x = s->x.data();
      const double* __restrict fl = s->f_load.data();
      const double* __restrict im = s->inv_mass.data();
      const std::uint8_t* __restrict fix = s->fixed.data();
      const bool track = fv != nullptr || c > 0.0;  // damping dissipation only when damping is on
      const double* __restrict m = s->mass.data();
      for (int a = 0; a < NN; ++a) {
        const std::ptrdiff_t n = cn[a];
        double fi[3] = {fe[3 * a], fe[3 * a + 1], fe[3 * a + 2]};
        views->subtract(n, fi);
        for (int i = 0; i < 3; ++i) {
          const std::ptrdiff_t d = 3 * n + i;
          double vn = v[d] + dt * ((fl[d] - fi[i]) * im[n] - c * v[d]);
          if (fix[d]) {  // prescribed dofs follow their velocity; their force gives the reaction
            vn = s->v_fixed[d];
            f[d] = fi[i];
          }
          if (track) diss += ((fv ? fv[3 * a + i] : 0.0) + c * m[n] * v[d]) * vn;
          v[d] = vn;
          x[d] += dt * vn;
        }
      }
      if (fv || c > 0.0) blk->cell_dissipation[cell] = dt * diss;
    }
    void finish() const {}
  };

  RawViews raw_sweep_, raw_all_;  // compute_terms() fills them (heap, apart from the sweep's writes)

  std::ptrdiff_t fused_step(bulk::Elements& blk) {
    LeapfrogSink sink{this, &blk, &raw_sweep_};
    return blk.for_each_cell_force(x.data(), blk.viscosity.empty() ? nullptr : v_half.data(), sink);
  }

  // Nodes of no bulk cell in a fused step: forces from the terms only.
  void update_free_nodes() {
    const double c = mass_damping;
    const std::ptrdiff_t nf = static_cast<std::ptrdiff_t>(free_nodes_.size());
    const RawViews& all = raw_all_;
#pragma omp parallel for schedule(static) if (nf > 4096)
    for (std::ptrdiff_t j = 0; j < nf; ++j) {
      const std::ptrdiff_t n = free_nodes_[static_cast<std::size_t>(j)];
      double fi[3] = {0.0, 0.0, 0.0};
      all.subtract(n, fi);
      double diss = 0.0;
      for (int i = 0; i < 3; ++i) {
        const std::ptrdiff_t d = 3 * n + i;
        double vn = v_half[d] + dt * ((f_load[d] - fi[i]) * inv_mass[n] - c * v_half[d]);
        if (fixed[d]) {
          vn = v_fixed[d];
          f_int[d] = fi[i];
        }
        diss += c * mass[n] * v_half[d] * vn;
        v_half[d] = vn;
        x[d] += dt * vn;
      }
      free_dissipation_[static_cast<std::size_t>(j)] = books(n) ? dt * diss : 0.0;  // a shared node's: booked once
    }
  }

  // The dof update of continuous layouts (forces already gathered into f_int).
  void update_dofs() {
    const std::ptrdiff_t nn = n_nodes();
    const double c = mass_damping;
#pragma omp parallel for schedule(static)
    for (std::ptrdiff_t n = 0; n < nn; ++n) {
      if (!owns(n)) {  // another rank's node
        work_buffer[n] = 0.0;
        continue;
      }
      const double im = inv_mass[n];
      double diss = 0.0;
      for (int i = 0; i < 3; ++i) {
        const std::ptrdiff_t d = 3 * n + i;
        double vn = v_half[d] + dt * ((f_load[d] - f_int[d]) * im - c * v_half[d]);
        if (fixed[d]) vn = v_fixed[d];
        diss += c * mass[n] * v_half[d] * vn;
        v_half[d] = vn;
        x[d] += dt * vn;
      }
      work_buffer[n] = books(n) ? dt * diss : 0.0;  // mass-damping dissipation of this node (a shared node's: booked once)
    }
  }

  [[noreturn]] void throw_inverted(std::ptrdiff_t cell) const {
    throw std::runtime_error("unstable or crushed element: cell " + std::to_string(cell) + " inverted (J <= 0) at step " + std::to_string(steps_done + 1) + ", t = " + std::to_string(time) + " s; reduce the time step or the loading rate");
  }

  // The support force that keeps a prescribed dof at constant velocity: m a = 0 =
  // f_load - f_int - c m v + R.
  void update_reactions() {
    for (std::size_t k = 0; k < pdofs.size(); ++k) {
      const std::int64_t d = pdofs[k];
      reaction[k] = f_int[d] - f_load[d] + mass_damping * mass[d / 3] * pvel[k];
    }
  }

  double open_interval_work() const {
    if (!interval_open) return 0.0;
    double w = 0.0;
    for (std::size_t k = 0; k < pdofs.size(); ++k)
      if (books(pdofs[k] / 3)) w += 0.5 * dt * reaction[k] * pvel[k];
    return w;
  }

  void close_reaction_interval() {
    sync();
    reaction_work += open_interval_work();
    interval_open = false;
  }

  void bank_load_work() {
    banked_load_work = load_work();
    x_ref_load = x;
  }

  // v_{n-1/2} from full-step velocities v_n at the current forces: v_n = v_{n-1/2} + dt/2 a_n
  // with a_n = (f_load - f_int)/m - c v_{n-1/2}.
  void set_full_step_velocity(const std::vector<double>& v) {
    sync();
    const double cd = 1.0 / (1.0 - 0.5 * dt * mass_damping);
    for (std::ptrdiff_t d = 0; d < n_dofs(); ++d)
      v_half[d] = (v[d] - 0.5 * dt * (f_load[d] - f_int[d]) * inv_mass[d / 3]) * cd;
    for (std::size_t k = 0; k < pdofs.size(); ++k) v_half[pdofs[k]] = pvel[k];
    if (any_viscosity()) forces_current = false;  // viscous forces depend on v_half
  }
};

}  // namespace fdem::solver
