// fdem::core::ForceTerm — the protocol of every force term of the explicit loop (cohesive
// elements, contact and platens, follower pressure, membrane, walls, ...). Doc:
// docs/architecture.md#force-terms.
//
// Calling rule: the solver calls compute() exactly once per time step, at the positions x_n
// (with v_{n-1/2}), in the order the terms were installed, before the bulk sweep; a term may
// read the state of the terms installed before it. The forces of the last compute() are then
// summed per node through forces(): a SlotGather (fixed slot order, so bitwise the same for any
// thread count) over the term's own force buffer, with a sign (+1: the term's force acts on the
// nodes, like a load or a contact force; -1: it is an internal resisting force, like a cohesive
// traction). forces() is read after every compute() (a term may rebuild its table).
// Energies are cumulative since begin() (work, dissipation) or current (stored): W, E_s, E_d, E_f
// of Eq. (17) are the solver's sums over its terms. Units: SI (N, m, J, s).
// Threads: compute() may use OpenMP inside; it must give the same doubles for any thread count.
#pragma once
#include <cstdint>

#include "fdem/core/archive.hpp"
#include "fdem/core/slot_gather.hpp"

namespace fdem::core {

/// The solver state a term sees at one compute().
struct StepState {
  const double* x = nullptr;       ///< positions x_n [node][3]
  const double* v_half = nullptr;  ///< velocities v_{n-1/2} [node][3]
  double t = 0.0;                  ///< time of x_n [s]
  double dt = 0.0;                 ///< time step [s]
  std::int64_t step = 0;           ///< steps done before x_n
};

/// A term's node forces: per node, scale x the sum of its slots in `force`.
struct GatherView {
  const SlotGather* table = nullptr;
  const double* force = nullptr;
  double scale = 1.0;  ///< +1: acting on the nodes; -1: internal (resisting) force
};

/// A term's share of the energy balance (Eq. 17).
struct TermEnergy {
  double work = 0.0;      ///< boundary work done on the system since begin() [J] (part of W)
  double stored = 0.0;    ///< energy stored now [J] (part of E_s)
  double fracture = 0.0;  ///< fracture dissipation since construction [J] (part of E_d)
  double friction = 0.0;  ///< friction dissipation since construction [J] (part of E_f)
};

class ForceTerm {
 public:
  virtual ~ForceTerm() = default;
  /// Short name, also the key of the term's energies ("cohesive", "contact", "pressure", ...).
  virtual const char* name() const = 0;
  /// Number of nodes of the layout the term was built on (must equal the solver's).
  virtual std::ptrdiff_t term_nodes() const = 0;
  /// The forces at x_n: once per step (see the calling rule). Throws std::runtime_error with a
  /// message naming the element if the geometry degenerates.
  virtual void compute(const StepState& s) = 0;
  /// The node forces of the last compute().
  virtual GatherView forces() const = 0;
  virtual TermEnergy energy() const = 0;
  /// The state at the solver's initialise() is the initial state: cumulative work restarts at 0.
  virtual void begin(const StepState&) {}
  /// Upper bound of the squared highest frequency the term adds (Weyl: the solver adds the
  /// bounds of all terms to the bulk's), for nodal masses mass[n_nodes] [1/s^2].
  virtual double omega2_bound(const double* mass) const = 0;
  /// The stiffness model behind omega2_bound as an operator: adds K v to Kv [n_nodes*3] and
  /// returns true; false (nothing added) if the term has none, and the assembled estimate of
  /// the time step (solver/stable_step.hpp) then adds its bound instead. Serial, fixed order.
  virtual bool add_stiffness(const double* /*v*/, double* /*Kv*/) const { return false; }
  /// False if the term acts only on nodes outside the bulk cells (a membrane): the solver then
  /// leaves it out of the fused bulk sweep.
  virtual bool on_bulk_nodes() const { return true; }
  /// Checkpoints: append every member that changes during a run (and the outputs of the last
  /// compute), in a fixed order, behind a tag with a size check; load reads them back. A run
  /// restored from save continues bitwise identically (docs/triaxial.md, "Checkpoints").
  virtual void save(Archive& a) const = 0;
  virtual void load(Archive& a) = 0;
};

}  // namespace fdem::core
