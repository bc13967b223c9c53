// fdem::core::NodeForceScatter — the per-node forces of a term whose candidate couples own force
// slots (contact, membrane contact). Most candidates do not touch; instead of letting the solver
// read every slot every step through the full node -> slot table, the couples in contact add
// their slots here after each narrow phase, in slot order, and the solver reads one slot per
// node. Each node's sum is then the full table's (the idle couples' slots are zero, and adding
// them in order changes no double): bitwise the same results, for any thread count (serial).
// Nodes given to set_exact_nodes are summed with core::ExactSum instead (order-independent:
// shared nodes whose forces come from several MPI ranks, docs/parallel.md); finish_exact() then
// writes their values.
#pragma once
#include <cstdint>
#include <vector>

#include "fdem/core/exact_sum.hpp"
#include "fdem/core/slot_gather.hpp"
#include "fdem/core/term.hpp"

namespace fdem::core {

class NodeForceScatter {
 public:
  /// n_slots slots, slot s on node node_of(s) (< 0: on no node of this rank, e.g. a ghost
  /// node): the nodes that have any get a slot in the table.
  /// `extra`: nodes that get a slot whether or not a couple has one (forces set() there).
  template <class NodeOf>
  void build(std::ptrdiff_t n_nodes, std::size_t n_slots, NodeOf node_of, const std::vector<std::int32_t>* extra = nullptr) {
    flag_.assign(static_cast<std::size_t>(n_nodes), 0);  // here: "has a slot"
    for (std::size_t s = 0; s < n_slots; ++s) {
      const std::int32_t n = node_of(s);
      if (n >= 0) flag_[static_cast<std::size_t>(n)] = 1;
    }
    if (extra)
      for (std::int32_t n : *extra) flag_[static_cast<std::size_t>(n)] = 1;
    for (std::int32_t n : exact_nodes_) flag_[static_cast<std::size_t>(n)] = 1;
    std::vector<std::int32_t> nodes;
    for (std::ptrdiff_t n = 0; n < n_nodes; ++n)
      if (flag_[static_cast<std::size_t>(n)]) nodes.push_back(static_cast<std::int32_t>(n));
    table_.build(n_nodes, nodes.size(), [&](std::size_t k) { return nodes[k]; },
                 [&](std::size_t k) { return 3 * static_cast<std::size_t>(nodes[k]); }, [](std::size_t) { return true; });
    force_.assign(3 * static_cast<std::size_t>(n_nodes), 0.0);
    flag_.assign(static_cast<std::size_t>(n_nodes), 0);  // from now on: "touched since clear()"
    touched_.clear();
  }
  /// The nodes summed exactly (each keeps a slot in the table); before build().
  void set_exact_nodes(const std::vector<std::int32_t>& nodes, std::ptrdiff_t n_nodes) {
    exact_nodes_ = nodes;
    exact_index_.assign(static_cast<std::size_t>(n_nodes), -1);
    for (std::size_t k = 0; k < nodes.size(); ++k) exact_index_[static_cast<std::size_t>(nodes[k])] = static_cast<std::int32_t>(k);
    exact_.assign(3 * nodes.size(), ExactSum{});
  }
  /// The exact accumulators, [k*3 + d] for exact node k (to be summed over ranks before finish).
  std::vector<ExactSum>& exact() { return exact_; }
  /// Writes the exact nodes' sums as their forces.
  void finish_exact() {
    for (std::size_t k = 0; k < exact_nodes_.size(); ++k) {
      const double f[3] = {exact_[3 * k].value(), exact_[3 * k + 1].value(), exact_[3 * k + 2].value()};
      set(exact_nodes_[k], f);
    }
  }

  /// Zeroes the nodes touched since the last clear (start of a narrow phase's scatter).
  void clear() {
    for (ExactSum& e : exact_) e.clear();
    for (const std::int32_t n : touched_) {
      for (int d = 0; d < 3; ++d) force_[3 * static_cast<std::size_t>(n) + d] = 0.0;
      flag_[static_cast<std::size_t>(n)] = 0;
    }
    touched_.clear();
  }
  /// Adds the 3 values f to node n (call in slot order).
  void add(std::int32_t n, const double* f) {
    if (!exact_index_.empty() && exact_index_[static_cast<std::size_t>(n)] >= 0) {
      ExactSum* e = &exact_[3 * static_cast<std::size_t>(exact_index_[static_cast<std::size_t>(n)])];
      e[0].add(f[0]);
      e[1].add(f[1]);
      e[2].add(f[2]);
      return;
    }
    double* o = &force_[3 * static_cast<std::size_t>(n)];
    o[0] += f[0];
    o[1] += f[1];
    o[2] += f[2];
    if (!flag_[static_cast<std::size_t>(n)]) {
      flag_[static_cast<std::size_t>(n)] = 1;
      touched_.push_back(n);
    }
  }
  /// Replaces node n's force by f (a node given as `extra` to build).
  void set(std::int32_t n, const double* f) {
    double* o = &force_[3 * static_cast<std::size_t>(n)];
    o[0] = f[0];
    o[1] = f[1];
    o[2] = f[2];
    if (!flag_[static_cast<std::size_t>(n)]) {
      flag_[static_cast<std::size_t>(n)] = 1;
      touched_.push_back(n);
    }
  }
  GatherView view() const { return {&table_, force_.data(), 1.0}; }
  const SlotGather& table() const { return table_; }
  const double* force() const { return force_.data(); }

 private:
  SlotGather table_;                 // one slot per node with couple slots, over force_
  std::vector<double> force_;        // [node*3]
  std::vector<std::uint8_t> flag_;
  std::vector<std::int32_t> touched_;
  std::vector<std::int32_t> exact_nodes_, exact_index_;  // [k] node; [node] k or -1
  std::vector<ExactSum> exact_;                           // [k*3 + d]
};

}  // namespace fdem::core
