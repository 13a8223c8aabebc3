// The shared medians: which element, even counts, empty input.
#include <gtest/gtest.h>

#include <cmath>

#include "binocle/stats.hpp"

using binocle::median;
using binocle::upper_median;

TEST(Stats, MedianAveragesTheMiddlePairAndNamesTheEmptyValue) {
  EXPECT_DOUBLE_EQ(median({3, 1, 2}, 0), 2);
  EXPECT_DOUBLE_EQ(median({4, 1, 3, 2}, 0), 2.5);
  EXPECT_DOUBLE_EQ(median({}, 0), 0);
  EXPECT_TRUE(std::isnan(median({}, NAN)));
}

TEST(Stats, UpperMedianIsAnElementAndNanWhenEmpty) {
  EXPECT_DOUBLE_EQ(upper_median({3, 1, 2}), 2);
  EXPECT_DOUBLE_EQ(upper_median({4, 1, 3, 2}), 3);
  EXPECT_DOUBLE_EQ(upper_median({-1}), -1);
  EXPECT_TRUE(std::isnan(upper_median({})));
}
