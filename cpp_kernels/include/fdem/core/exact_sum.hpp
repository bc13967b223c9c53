// fdem::core::ExactSum — a sum whose result does not depend on the order or the grouping of its
// terms: each double is rounded to the grid 2^-kFractionBits and added as a 128-bit integer. The
// forces that several MPI ranks add to shared objects (the membrane nodes, the platens) are summed
// this way in every run, one process included, so that 1 and N ranks give the same bits
// (docs/parallel.md). Resolution 2^-80 ~ 8e-25 (N); range |sum| < 2^46 ~ 7e13 (N); a non-finite
// term makes the value NaN.
#pragma once
#include <cmath>
#include <cstring>
#include <limits>

namespace fdem::core {

class ExactSum {
 public:
  static constexpr int kFractionBits = 80;

  void add(double f) {
    const double s = std::nearbyint(std::ldexp(f, kFractionBits));  // round to nearest (even) on the grid
    if (!(std::fabs(s) < kLimit)) {
      bad_ = true;
      return;
    }
    acc_ += static_cast<__int128>(s);  // s is an integer below 2^126: exact
  }
  void add(const ExactSum& o) {
    acc_ += o.acc_;
    bad_ = bad_ || o.bad_;
  }
  double value() const {
    if (bad_) return std::numeric_limits<double>::quiet_NaN();
    return std::ldexp(static_cast<double>(acc_), -kFractionBits);
  }
  void clear() {
    acc_ = 0;
    bad_ = false;
  }
  bool zero() const { return acc_ == 0 && !bad_; }

  // Raw form (MPI exchange): 16 bytes of the integer, then the flag.
  static constexpr int kBytes = 17;
  void pack(unsigned char* b) const {
    std::memcpy(b, &acc_, 16);
    b[16] = bad_ ? 1 : 0;
  }
  static ExactSum unpack(const unsigned char* b) {
    ExactSum s;
    std::memcpy(&s.acc_, b, 16);
    s.bad_ = b[16] != 0;
    return s;
  }

 private:
  static constexpr double kLimit = 8.507059173023462e37;  // 2^126
  __int128 acc_ = 0;
  bool bad_ = false;
};

}  // namespace fdem::core
