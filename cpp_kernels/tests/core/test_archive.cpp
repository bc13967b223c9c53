// Tests of fdem::core::Archive (cpp_kernels/include/fdem/core/archive.hpp): values and vectors
// read back bitwise; a section of another name or size is refused with a message; next_is tells
// whether a later-version section follows without reading it, so that a checkpoint written
// before the section existed still loads (the solver's "local damping").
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

TEST(Archive, NextIsPeeksAtTheNextSectionWithoutReadingIt) {
  Archive with, without;
  for (Archive* a : {&with, &without}) a->put(1.0);
  with.tag("local damping", 1);
  with.put(0.7);
  for (Archive* a : {&with, &without}) a->tag("terms", 2);
  for (Archive* a : {&with, &without}) {
    Archive r(a->bytes);
    double first = 0.0, alpha = 0.0;
    r.get(first);
    EXPECT_FALSE(r.next_is("local"));  // a prefix of the name is not the name
    EXPECT_FALSE(r.next_is("local damping!"));
    if (r.next_is("local damping")) {
      r.expect("local damping", 1);
      r.get(alpha);
    }
    EXPECT_TRUE(r.next_is("terms"));
    r.expect("terms", 2);
    EXPECT_TRUE(r.done());
    EXPECT_FALSE(r.next_is("terms"));  // at the end
    EXPECT_EQ(alpha, a == &with ? 0.7 : 0.0);
  }
}
