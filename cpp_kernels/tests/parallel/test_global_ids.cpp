// parallel::GlobalIds: the whole model's numbers of a rank's nodes or elements (a model of some
// of the particles, in their order): global() and local() inverse of each other, -1 for what
// the model does not hold, bad tables refused; the identity of a whole model.
#include <gtest/gtest.h>

#include <cstdint>
#include <stdexcept>
#include <vector>

#include "fdem/parallel/global_ids.hpp"

using fdem::parallel::GlobalIds;

TEST(GlobalIds, ATableMapsBothWaysAndAnswersMinusOneForWhatItDoesNotHold) {
  // particles 1 and 3 of a model whose particles have nodes [0, 4), [4, 9), [9, 11), [11, 17)
  const std::vector<std::int32_t> ids = {4, 5, 6, 7, 8, 11, 12, 13, 14, 15, 16};
  const GlobalIds g = GlobalIds::table(ids.data(), static_cast<std::ptrdiff_t>(ids.size()), "nodes");
  EXPECT_FALSE(g.is_identity());
  EXPECT_EQ(g.size(), 11);
  for (std::int32_t k = 0; k < 11; ++k) {
    EXPECT_EQ(g.global(k), ids[static_cast<std::size_t>(k)]);
    EXPECT_EQ(g.local(g.global(k)), k);
  }
  for (std::int32_t absent : {-1, 0, 3, 9, 10, 17, 1000}) EXPECT_EQ(g.local(absent), -1) << absent;
}

TEST(GlobalIds, TheIdentityHoldsItsRangeOnly) {
  const GlobalIds g = GlobalIds::identity(5);
  EXPECT_TRUE(g.is_identity());
  for (std::int32_t k = 0; k < 5; ++k) EXPECT_EQ(g.local(g.global(k)), k);
  EXPECT_EQ(g.local(5), -1);
  EXPECT_EQ(g.local(-1), -1);
}

TEST(GlobalIds, ATableThatDoesNotIncreaseStrictlyOrIsNegativeIsRefused) {
  for (const std::vector<std::int32_t>& bad : {std::vector<std::int32_t>{1, 1}, {3, 2}, {-2, 0}}) {
    try {
      GlobalIds::table(bad.data(), static_cast<std::ptrdiff_t>(bad.size()), "contact nodes");
      FAIL() << "accepted a bad table";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("contact nodes: global numbers must be non-negative and strictly increasing"), std::string::npos);
    }
  }
}
