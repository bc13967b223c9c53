// fdem::core::RoundedSum — the correctly rounded sum of any number of finite doubles (Shewchuk's
// non-overlapping partials, as Python's math.fsum): the result is the exact sum rounded once,
// so it is the same bits for any order and grouping of the terms, and the partials of several
// sums (the MPI ranks' shares) merge into the sum of them all. Unlike core::ExactSum it has no
// fixed range (the Lanczos dot products of the stable step reach 1e30); it costs a few
// operations per term more. Non-finite terms give NaN.
#pragma once
#include <cmath>
#include <limits>
#include <vector>

namespace fdem::core {

class RoundedSum {
 public:
  void add(double x) {
    if (!std::isfinite(x)) {
      finite_ = false;
      return;
    }
    std::size_t i = 0;
    for (std::size_t j = 0; j < p_.size(); ++j) {
      double y = p_[j];
      if (std::fabs(x) < std::fabs(y)) std::swap(x, y);
      const double hi = x + y;
      const double lo = y - (hi - x);
      if (lo != 0.0) p_[i++] = lo;
      x = hi;
    }
    p_.resize(i);
    p_.push_back(x);
    if (!std::isfinite(x)) finite_ = false;  // the sum overflowed
  }
  /// Adds another sum exactly (its partials).
  void add(const RoundedSum& o) {
    for (double x : o.p_) add(x);
    finite_ = finite_ && o.finite_;
  }
  const std::vector<double>& partials() const { return p_; }
  bool finite() const { return finite_; }

  /// The exact sum of the terms, rounded to the nearest double (ties to even).
  double value() const {
    if (!finite_) return std::numeric_limits<double>::quiet_NaN();
    std::size_t n = p_.size();
    if (n == 0) return 0.0;
    double hi = p_[--n], lo = 0.0;
    while (n > 0) {
      const double x = hi, y = p_[--n];
      hi = x + y;
      lo = y - (hi - x);
      if (lo != 0.0) break;
    }
    // round half-even across the partials: the rest of the partials tip a tie
    if (n > 0 && ((lo < 0.0 && p_[n - 1] < 0.0) || (lo > 0.0 && p_[n - 1] > 0.0))) {
      const double y = 2.0 * lo, x = hi + y;
      if (y == x - hi) hi = x;
    }
    return hi;
  }

 private:
  std::vector<double> p_;  // non-overlapping, increasing magnitude
  bool finite_ = true;
};

}  // namespace fdem::core
