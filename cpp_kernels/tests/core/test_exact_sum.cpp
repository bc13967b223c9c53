// core::ExactSum: the same bits for any order and grouping of the terms, within the grid's
// resolution of the exact sum, NaN for a term out of range; and NodeForceScatter's exact nodes.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>
#include <vector>

#include "fdem/core/exact_sum.hpp"
#include "fdem/core/node_force_scatter.hpp"

using fdem::core::ExactSum;

namespace {
std::vector<double> terms(int n, unsigned seed) {
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0), e(-12.0, 4.0);
  std::vector<double> t(static_cast<std::size_t>(n));
  for (double& x : t) x = u(g) * std::pow(10.0, e(g));  // 16 decades of magnitude, both signs
  return t;
}
}  // namespace

TEST(ExactSum, AnyOrderAndGroupingGiveTheSameBits) {
  const std::vector<double> t = terms(5000, 1);
  ExactSum ref;
  for (double x : t) ref.add(x);
  std::mt19937_64 g(2);
  for (int trial = 0; trial < 5; ++trial) {
    std::vector<double> p = t;
    std::shuffle(p.begin(), p.end(), g);
    ExactSum a, b;  // two "ranks", each a part, then added
    const std::size_t cut = 1 + g() % (p.size() - 1);
    for (std::size_t i = 0; i < p.size(); ++i) (i < cut ? a : b).add(p[i]);
    a.add(b);
    EXPECT_EQ(a.value(), ref.value());
    double plain = 0.0;  // a plain double sum depends on the order (the reason for ExactSum)
    for (double x : p) plain += x;
    EXPECT_NEAR(plain, ref.value(), 1e-9 * std::fabs(ref.value()) + 1e-3);
  }
}

TEST(ExactSum, IsTheExactSumWithinTheGridResolution) {
  const std::vector<double> t = terms(2000, 3);
  ExactSum s;
  long double exact = 0.0L;  // 64-bit mantissa, terms >= 1e-12: |error| far below 1e-16 relative
  for (double x : t) {
    s.add(x);
    exact += static_cast<long double>(x);
  }
  const double grid = std::ldexp(1.0, -ExactSum::kFractionBits);
  EXPECT_LE(std::fabs(static_cast<long double>(s.value()) - exact), 0.5L * std::fabs(exact) * 1.2e-16L + 2000.0L * grid);
  ExactSum one;
  one.add(1.0);
  one.add(-1.0);
  EXPECT_TRUE(one.zero());
  ExactSum tiny;  // below the grid: rounds to zero
  tiny.add(1e-30);
  EXPECT_EQ(tiny.value(), 0.0);
}

TEST(ExactSum, TheInLineRoundingIsBitwiseThatOfNearbyintAndTheInt128Conversion) {
  // the reference: the grid rounding and conversion written with the library calls
  auto reference = [](const std::vector<double>& t) {
    __int128 acc = 0;
    for (double f : t) acc += static_cast<__int128>(std::nearbyint(std::ldexp(f, ExactSum::kFractionBits)));
    return acc;
  };
  std::mt19937_64 g(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0), e(-30.0, 13.0);
  std::vector<double> t;
  for (int i = 0; i < 200000; ++i) t.push_back(u(g) * std::pow(10.0, e(g)));  // 1e-30 .. 1e13 N
  const double grid = std::ldexp(1.0, -ExactSum::kFractionBits);
  for (double k : {0.5, 1.5, 2.5, -0.5, -1.5, 3.0, 1e6 + 0.5, -7e9 - 0.5})
    t.push_back(k * grid);  // ties: to even
  for (double b : {std::ldexp(1.0, 52), std::ldexp(1.0, 52) - 0.5, std::ldexp(1.0, 52) + 1.0, std::ldexp(1.0, 63),
                   std::ldexp(1.0, 63) - 1024.0, std::ldexp(1.0, 125), std::ldexp(1.0, 126) - std::ldexp(1.0, 73)})
    for (double sgn : {1.0, -1.0}) t.push_back(sgn * b * grid);  // the boundaries of the two branches and halves
  t.push_back(-0.0);
  t.push_back(std::numeric_limits<double>::denorm_min());
  for (std::size_t a = 0; a < t.size(); a += 1000) {  // in groups: a wrong term would show in its group
    const std::vector<double> part(t.begin() + static_cast<std::ptrdiff_t>(a),
                                   t.begin() + static_cast<std::ptrdiff_t>(std::min(t.size(), a + 1000)));
    ExactSum s;
    for (double f : part) s.add(f);
    unsigned char b[ExactSum::kBytes];
    s.pack(b);
    __int128 acc;
    std::memcpy(&acc, b, 16);
    EXPECT_TRUE(acc == reference(part)) << "terms " << a << ".." << a + part.size();
    EXPECT_EQ(b[16], 0);
  }
}

TEST(ExactSum, ATermOutOfRangeOrNotFiniteGivesNaN) {
  for (double bad : {1e40, -1e40, std::nan(""), std::numeric_limits<double>::infinity()}) {
    ExactSum s;
    s.add(1.0);
    s.add(bad);
    EXPECT_TRUE(std::isnan(s.value())) << bad;
  }
  unsigned char b[ExactSum::kBytes];
  ExactSum s;
  s.add(-3.25);
  s.pack(b);
  EXPECT_EQ(ExactSum::unpack(b).value(), -3.25);
}

TEST(NodeForceScatter, ExactNodesSumTheirSlotsInAnyOrderToTheSameBits) {
  fdem::core::NodeForceScatter a, b;
  const std::vector<std::int32_t> slot_node = {0, 2, 2, 1, 2, 0, 2};
  const std::vector<double> t = terms(3 * static_cast<int>(slot_node.size()), 5);
  for (auto* s : {&a, &b}) {
    s->set_exact_nodes({2}, 3);
    s->build(3, slot_node.size(), [&](std::size_t k) { return slot_node[k]; });
    s->clear();
  }
  for (std::size_t k = 0; k < slot_node.size(); ++k) a.add(slot_node[k], &t[3 * k]);
  for (std::size_t k = slot_node.size(); k-- > 0;) b.add(slot_node[k], &t[3 * k]);
  a.finish_exact();
  b.finish_exact();
  ExactSum ref[3];
  for (std::size_t k = 0; k < slot_node.size(); ++k)
    if (slot_node[k] == 2)
      for (int d = 0; d < 3; ++d) ref[d].add(t[3 * k + static_cast<std::size_t>(d)]);
  for (int d = 0; d < 3; ++d) {
    EXPECT_EQ(a.force()[6 + d], ref[d].value());
    EXPECT_EQ(b.force()[6 + d], a.force()[6 + d]);
    EXPECT_EQ(a.force()[d], t[static_cast<std::size_t>(d)] + t[15 + static_cast<std::size_t>(d)]);  // node 0: a plain sum in slot order
  }
}
