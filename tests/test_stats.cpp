// The shared medians: which element, even counts, empty input.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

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

// The network against the 0-1 principle (a min/max network selects rank k of every input iff it
// does so for every input of 0s and 1s): all 2^25 of them.
TEST(Stats, MedianOf25IsRank12OfEveryZeroOneInput) {
  long failures = 0;
  for (uint32_t bits = 0; bits < (1u << 25); ++bits) {
    float v[25];
    for (int b = 0; b < 25; ++b) v[b] = float((bits >> b) & 1u);
    const float want = std::popcount(bits) >= 13 ? 1.f : 0.f;  // 13 or more ones: rank 12 is a 1
    failures += binocle::median_of_25(v) != want;
  }
  EXPECT_EQ(failures, 0);
}

TEST(Stats, MedianOf25MatchesNthElementOnRandomValues) {
  std::mt19937 rng(25);
  std::uniform_int_distribution<int> level(0, 30);  // few levels: many ties
  for (int t = 0; t < 20000; ++t) {
    float v[25];
    for (float& x : v) x = float(level(rng)) * 0.25f;
    std::vector<float> s(v, v + 25);
    std::nth_element(s.begin(), s.begin() + 12, s.end());
    ASSERT_EQ(binocle::median_of_25(v), s[12]) << "trial " << t;
  }
}

// The same for the double networks: every 0-1 input for 21 values, random 0-1 inputs for 41 (2^41
// is too many; the generator's folding and pruning are the ones checked exhaustively above).
TEST(Stats, MedianOf21And41AreTheirMiddleRankOnZeroOneInputs) {
  long failures = 0;
  for (uint32_t bits = 0; bits < (1u << 21); ++bits) {
    double v[21];
    for (int b = 0; b < 21; ++b) v[b] = double((bits >> b) & 1u);
    failures += binocle::median_of_21(v) != (std::popcount(bits) >= 11 ? 1.0 : 0.0);
  }
  std::mt19937_64 rng(41);
  for (int t = 0; t < 1000000; ++t) {
    const uint64_t bits = rng() & ((uint64_t(1) << 41) - 1);
    double v[41];
    for (int b = 0; b < 41; ++b) v[b] = double((bits >> b) & 1u);
    failures += binocle::median_of_41(v) != (std::popcount(bits) >= 21 ? 1.0 : 0.0);
  }
  EXPECT_EQ(failures, 0);
}

TEST(Stats, MedianOf21And41MatchNthElementOnRandomValues) {
  std::mt19937 rng(2141);
  std::uniform_int_distribution<int> level(0, 40);
  for (int t = 0; t < 20000; ++t) {
    std::vector<double> v(41);
    for (double& x : v) x = level(rng) * 0.125 - 2;
    std::vector<double> s = v;
    std::nth_element(s.begin(), s.begin() + 20, s.end());
    ASSERT_EQ(binocle::median_of_41(v.data()), s[20]) << "trial " << t;
    s.assign(v.begin(), v.begin() + 21);
    std::nth_element(s.begin(), s.begin() + 10, s.end());
    ASSERT_EQ(binocle::median_of_21(v.data()), s[10]) << "trial " << t;
  }
}
