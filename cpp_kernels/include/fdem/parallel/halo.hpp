// fdem::parallel::NodeHalo — ghost copies of other ranks' nodes, kept current: the positions
// x_n and velocities v_{n-1/2} of the nodes this rank needs (the nodes of the contact elements of
// other ranks near its own), sent by their owners at every step. The ranks name the nodes by
// their global numbers (GlobalIds: each rank's model may hold other nodes). Calling rule: build()
// (collective) after each contact search, exchange() (collective among the neighbours) once per
// step. Doc: docs/parallel.md.
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "fdem/parallel/communicator.hpp"
#include "fdem/parallel/global_ids.hpp"

namespace fdem::parallel {

class NodeHalo {
 public:
  /// need[r] = the nodes (this model's numbers) owned by rank r that this rank reads
  /// (need[rank()] is ignored); nodes = the global numbers of this model's nodes. Collective:
  /// every owner learns what to send, in the order asked.
  void build(const Communicator& c, const std::vector<std::vector<std::int32_t>>& need, const GlobalIds& nodes) {
    std::vector<std::vector<std::int32_t>> ask(static_cast<std::size_t>(c.size()));
    for (std::size_t r = 0; r < need.size() && r < ask.size(); ++r)
      if (static_cast<int>(r) != c.rank())
        for (std::int32_t n : need[r]) ask[r].push_back(nodes.global(n));
    build_named(c, need, ask, nodes);
  }
  /// As build, the nodes named by the caller: need[r][k] (this rank's slot, which its model's
  /// numbering need not hold: a ghost element's node) is rank r's node ask[r][k] (global).
  void build_named(const Communicator& c, const std::vector<std::vector<std::int32_t>>& need,
                   std::vector<std::vector<std::int32_t>> ask, const GlobalIds& nodes) {
    ranks_.clear();
    send_.clear();
    recv_.clear();
    if (c.serial()) return;
    ask.resize(static_cast<std::size_t>(c.size()));
    ask[static_cast<std::size_t>(c.rank())].clear();
    for (std::size_t r = 0; r < ask.size(); ++r)
      if (static_cast<int>(r) != c.rank() && (r >= need.size() ? 0 : need[r].size()) != ask[r].size())
        throw std::invalid_argument("halo: one global number per needed node");
    const std::vector<std::vector<std::int32_t>> asked = c.alltoallv(ask);
    for (int r = 0; r < c.size(); ++r) {
      const auto& out = asked[static_cast<std::size_t>(r)];
      if (ask[static_cast<std::size_t>(r)].empty() && out.empty()) continue;
      ranks_.push_back(r);
      recv_.push_back(need[static_cast<std::size_t>(r)]);
      std::vector<std::int32_t> send;
      send.reserve(out.size());
      for (std::int32_t g : out) {
        const std::int32_t n = nodes.local(g);
        if (n < 0) throw std::runtime_error("halo: rank " + std::to_string(r) + " asked for node " + std::to_string(g) + ", which rank " +
                                            std::to_string(c.rank()) + " does not hold");
        send.push_back(n);
      }
      send_.push_back(std::move(send));
    }
    sbuf_.resize(ranks_.size());
    rbuf_.resize(ranks_.size());
    for (std::size_t k = 0; k < ranks_.size(); ++k) {
      sbuf_[k].resize(6 * send_[k].size());
      rbuf_[k].resize(6 * recv_[k].size());
    }
  }

  /// x and v [node][3] of the ghost nodes from their owners (this rank's nodes are sent).
  void exchange(const Communicator& c, double* x, double* v) {
    if (ranks_.empty()) return;
    for (std::size_t k = 0; k < ranks_.size(); ++k) {
      double* b = sbuf_[k].data();
      for (std::int32_t n : send_[k])
        for (const double* src : {x, v})
          for (int d = 0; d < 3; ++d) *b++ = src[3 * static_cast<std::size_t>(n) + static_cast<std::size_t>(d)];
    }
    c.exchange(ranks_, sbuf_, rbuf_, kTag);
    for (std::size_t k = 0; k < ranks_.size(); ++k) {
      const double* b = rbuf_[k].data();
      for (std::int32_t n : recv_[k])
        for (double* dst : {x, v})
          for (int d = 0; d < 3; ++d) dst[3 * static_cast<std::size_t>(n) + static_cast<std::size_t>(d)] = *b++;
    }
  }

  std::size_t n_ghost() const {
    std::size_t n = 0;
    for (const auto& r : recv_) n += r.size();
    return n;
  }

 private:
  static constexpr int kTag = 7301;
  std::vector<int> ranks_;
  std::vector<std::vector<std::int32_t>> send_, recv_;
  std::vector<std::vector<double>> sbuf_, rbuf_;
};

}  // namespace fdem::parallel
