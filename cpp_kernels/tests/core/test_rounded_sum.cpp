// core::RoundedSum: the correctly rounded sum (as Python's math.fsum) for any order and grouping
// of the terms, merged partials included; cases where a plain sum loses everything.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "fdem/core/rounded_sum.hpp"

using fdem::core::RoundedSum;

namespace {
double rounded(const std::vector<double>& t) {
  RoundedSum s;
  for (double x : t) s.add(x);
  return s.value();
}
}  // namespace

TEST(RoundedSum, CancellationsAPlainSumGetsWrongComeOutExact) {
  EXPECT_EQ(rounded({1e100, 1.0, -1e100}), 1.0);
  EXPECT_EQ(rounded({0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1}), 1.0);  // a plain sum: 0.9999999999999999
  EXPECT_EQ(rounded({1.0, 1e-16, 1e-16}), 1.0000000000000002);                 // the tail rounds up together
  EXPECT_EQ(rounded({}), 0.0);
  EXPECT_TRUE(std::isnan(rounded({1.0, std::numeric_limits<double>::infinity()})));
}

TEST(RoundedSum, AnyOrderAndAnySplitIntoMergedSumsGiveTheSameBits) {
  std::mt19937_64 g(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0), e(-20.0, 30.0);
  std::vector<double> t(20000);
  for (double& x : t) x = u(g) * std::pow(10.0, e(g));  // 50 decades, both signs (Lanczos dots reach 1e30)
  const double ref = rounded(t);
  for (int round = 0; round < 5; ++round) {
    std::shuffle(t.begin(), t.end(), g);
    EXPECT_EQ(rounded(t), ref);
    RoundedSum a, b, c, all;  // three "ranks", merged by their partials
    for (std::size_t i = 0; i < t.size(); ++i) (i % 3 == 0 ? a : i % 3 == 1 ? b : c).add(t[i]);
    for (const RoundedSum* s : {&c, &a, &b})
      for (double p : s->partials()) all.add(p);
    EXPECT_EQ(all.value(), ref);
  }
}
