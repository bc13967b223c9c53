// fdem::parallel::NodeHalo — ghost copies of other ranks' nodes, kept current: the positions
// x_n and velocities v_{n-1/2} of the nodes this rank needs (the nodes of the contact elements of
// other ranks near its own), sent by their owners at every step. Node ids are the model's (the
// same on every rank). Calling rule: build() (collective) after each contact search, exchange()
// (collective among the neighbours) once per step. Doc: docs/parallel.md.
#pragma once
#include <cstdint>
#include <vector>

#include "fdem/parallel/communicator.hpp"

namespace fdem::parallel {

class NodeHalo {
 public:
  /// need[r] = the nodes owned by rank r that this rank reads (need[rank()] is ignored).
  /// Collective: every owner learns what to send, in the order asked.
  void build(const Communicator& c, const std::vector<std::vector<std::int32_t>>& need) {
    ranks_.clear();
    send_.clear();
    recv_.clear();
    if (c.serial()) return;
    std::vector<std::vector<std::int32_t>> ask(need.begin(), need.end());
    ask.resize(static_cast<std::size_t>(c.size()));
    ask[static_cast<std::size_t>(c.rank())].clear();
    const std::vector<std::vector<std::int32_t>> asked = c.alltoallv(ask);
    for (int r = 0; r < c.size(); ++r) {
      const auto& in = ask[static_cast<std::size_t>(r)];
      const auto& out = asked[static_cast<std::size_t>(r)];
      if (in.empty() && out.empty()) continue;
      ranks_.push_back(r);
      recv_.push_back(in);
      send_.push_back(out);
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
