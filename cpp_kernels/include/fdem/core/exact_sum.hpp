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

static_assert(sizeof(long long) == 8, "ExactSum splits its terms into 64-bit halves");

namespace fdem::core {

class ExactSum {
 public:
  static constexpr int kFractionBits = 80;

  // In-line arithmetic only (this runs for every force on a membrane node at every step):
  // nearbyint, ldexp and the double -> __int128 conversion are library calls.
  void add(double f) {
    const double x = f * kScale;  // f 2^80: exact (a power of two) below the limit
    if (!(std::fabs(x) < kLimit)) {
      bad_ = true;
      return;
    }
    // round to the grid, to nearest, ties to even (the rounding of the add; 2^52 is even): below
    // 2^52 the sum with 2^52 has unit spacing, above it x is an integer already
    const double c = std::copysign(k2p52, x);
    const double s = std::fabs(x) < k2p52 ? (x + c) - c : x;
    // the integer s (|s| < 2^126) as hi 2^63 + lo, both exact and below 2^63: two int64 conversions
    const double hi = std::trunc(s * k2m63);
    const double lo = s - hi * k2p63;
    acc_ += static_cast<__int128>(static_cast<long long>(hi)) * kInt2p63 + static_cast<long long>(lo);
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
  static constexpr double kScale = 1208925819614629174706176.0;  // 2^80 = 2^kFractionBits
  static constexpr double k2p52 = 4503599627370496.0;
  static constexpr double k2p63 = 9223372036854775808.0;
  static constexpr double k2m63 = 1.0 / 9223372036854775808.0;
  static constexpr __int128 kInt2p63 = static_cast<__int128>(1) << 63;
  __int128 acc_ = 0;
  bool bad_ = false;
};

}  // namespace fdem::core
