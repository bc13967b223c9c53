// Tests of fdem::core::Archive (cpp_kernels/include/fdem/core/archive.hpp): values and vectors
// read back bitwise; a section of another name or size is refused with a message.
#include "fdem/core/archive.hpp"

#include <gtest/gtest.h>

#include <stdexcept>
#include <vector>

using fdem::core::Archive;

TEST(Archive, ValuesAndVectorsComeBackBitwise) {
  Archive a;
  a.tag("solver", 3);
  a.put(0.1);
  a.put(std::vector<double>{1.5, -2.25e-300, 3.0});
  a.put(std::int64_t{-7});
  Archive b(a.bytes);
  b.expect("solver", 3);
  double x = 0.0;
  std::vector<double> v;
  std::int64_t k = 0;
  b.get(x);
  b.get(v);
  b.get(k);
  EXPECT_EQ(x, 0.1);
  EXPECT_EQ(v, (std::vector<double>{1.5, -2.25e-300, 3.0}));
  EXPECT_EQ(k, -7);
  EXPECT_TRUE(b.done());
}

TEST(Archive, AnotherSectionOrSizeIsRefused) {
  Archive a;
  a.tag("solver", 3);
  Archive wrong_name(a.bytes), wrong_size(a.bytes);
  EXPECT_THROW(wrong_name.expect("terms", 3), std::invalid_argument);
  EXPECT_THROW(wrong_size.expect("solver", 4), std::invalid_argument);
}
