// fdem::parallel::GlobalIds — the whole model's numbers of one kind of a rank's entities (its
// nodes, or its contact elements). A rank's model holds some of the particles in their order, so
// its local numbers run in the order of the global ones: global() is a table, local() a binary
// search. What ranks exchange (ghost nodes, couples) is named by global numbers.
// Doc: docs/parallel.md, "Distributing the memory".
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace fdem::parallel {

class GlobalIds {
 public:
  /// The identity on n entities (a model that is the whole one).
  static GlobalIds identity(std::ptrdiff_t n) {
    GlobalIds g;
    g.n_ = n;
    return g;
  }
  /// ids[k] = the global number of local entity k: non-negative, strictly increasing.
  static GlobalIds table(const std::int32_t* ids, std::ptrdiff_t n, const char* what) {
    GlobalIds g;
    g.n_ = n;
    g.ids_.assign(ids, ids + n);
    for (std::ptrdiff_t k = 0; k < n; ++k)
      if (ids[k] < 0 || (k > 0 && ids[k] <= ids[k - 1]))
        throw std::invalid_argument(std::string(what) + ": global numbers must be non-negative and strictly increasing (entity " +
                                    std::to_string(k) + ")");
    g.table_ = true;
    return g;
  }

  std::ptrdiff_t size() const { return n_; }
  bool is_identity() const { return !table_; }

  std::int32_t global(std::int32_t local) const { return table_ ? ids_[static_cast<std::size_t>(local)] : local; }
  /// The local number of a global one, or -1 if this model does not hold it.
  std::int32_t local(std::int32_t global) const {
    if (!table_) return global >= 0 && global < n_ ? global : -1;
    const auto it = std::lower_bound(ids_.begin(), ids_.end(), global);
    return it != ids_.end() && *it == global ? static_cast<std::int32_t>(it - ids_.begin()) : -1;
  }

 private:
  std::ptrdiff_t n_ = 0;
  bool table_ = false;
  std::vector<std::int32_t> ids_;
};

}  // namespace fdem::parallel
