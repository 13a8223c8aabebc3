// The shared statistics: which element, even counts, quantile ranks, the k-th smallest by every
// path, and the one rule for empty input (NaN).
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

TEST(Stats, MedianAveragesTheMiddlePairOfAnEvenCount) {
  EXPECT_DOUBLE_EQ(median({3, 1, 2}), 2);
  EXPECT_DOUBLE_EQ(median({4, 1, 3, 2}), 2.5);
  EXPECT_DOUBLE_EQ(median({7}), 7);
  std::vector<float> f{4.5f, 1, 3, 2};
  EXPECT_DOUBLE_EQ(binocle::median_inplace(f), 2.5);
  EXPECT_DOUBLE_EQ(binocle::median_or({4, 1, 3, 2}, -1), 2.5);
  EXPECT_DOUBLE_EQ(binocle::median_or({}, -1), -1);
}

// One rule: an empty sample has no statistic, NaN from every function.
TEST(Stats, EveryStatisticOfAnEmptySampleIsNan) {
  std::vector<double> e;
  std::vector<float> ef;
  EXPECT_TRUE(std::isnan(median({})));
  EXPECT_TRUE(std::isnan(binocle::median_inplace(e)));
  EXPECT_TRUE(std::isnan(binocle::median_inplace(ef)));
  EXPECT_TRUE(std::isnan(upper_median({})));
  EXPECT_TRUE(std::isnan(binocle::upper_median_inplace(e)));
  EXPECT_TRUE(std::isnan(binocle::select_kth_inplace(e, 0)));
  EXPECT_TRUE(std::isnan(binocle::select_kth_inplace(ef, 0)));
  EXPECT_TRUE(std::isnan(binocle::quantile({}, 0.5)));
  EXPECT_TRUE(std::isnan(binocle::quantile_inplace(e, 0)));
  EXPECT_TRUE(std::isnan(binocle::robust_sigma({})));
  EXPECT_TRUE(std::isnan(binocle::mad_sigma({})));
  EXPECT_TRUE(std::isnan(binocle::median_abs_deviation({}, 0)));
}

TEST(Stats, QuantileIsTheNearestRankWithTheEndpointsTheExtremes) {
  const std::vector<double> v{5, 1, 4, 2, 3, 9, 0, 7, 8, 6};  // 0 .. 9
  EXPECT_EQ(binocle::quantile(v, 0), 0);
  EXPECT_EQ(binocle::quantile(v, 1), 9);
  EXPECT_EQ(binocle::quantile(v, -0.5), 0);  // p clamped to [0, 1]
  EXPECT_EQ(binocle::quantile(v, 2), 9);
  EXPECT_EQ(binocle::quantile(v, 0.5), 5);  // rank round(4.5) = 5: the upper median
  EXPECT_EQ(binocle::quantile(v, 0.9), 8);  // rank round(8.1)
  EXPECT_EQ(binocle::quantile(v, 0.95), 9);  // rank round(8.55)
  EXPECT_EQ(binocle::quantile(v, 0.5), upper_median(v));
}

// Every path of select_kth_inplace (rank counting <= 64, nth_element, the sampled bracket >= 8192)
// against a full sort, with ties and with skewed values that put k near the bracket's edges.
TEST(Stats, SelectKthEqualsSortingAtEverySize) {
  std::mt19937 rng(7);
  for (const size_t n : {1, 2, 3, 17, 64, 65, 500, 8191, 8192, 20000, 100000}) {
    for (const int kind : {0, 1, 2}) {
      std::vector<double> v(n);
      std::uniform_real_distribution<double> u(-5, 5);
      std::uniform_int_distribution<int> lv(0, 6);
      for (double& x : v) x = kind == 0 ? u(rng) : kind == 1 ? double(lv(rng)) : std::exp(3 * u(rng));
      std::vector<double> s = v;
      std::sort(s.begin(), s.end());
      std::vector<float> vf(v.begin(), v.end()), sf(vf);
      std::sort(sf.begin(), sf.end());
      for (const size_t k : {size_t(0), n / 100, n / 4, n / 2, n - 1 - n / 100, n - 1}) {
        std::vector<double> w = v;
        ASSERT_EQ(binocle::select_kth_inplace(w, k), s[k]) << "n " << n << " kind " << kind << " k " << k;
        std::vector<float> wf = vf;
        ASSERT_EQ(binocle::select_kth_inplace(wf, k), double(sf[k])) << "n " << n << " kind " << kind << " k " << k;
      }
      std::vector<double> w = v;
      EXPECT_EQ(binocle::select_kth_inplace(w, n + 5), s[n - 1]);  // past the end: the maximum
      EXPECT_EQ(upper_median(v), s[n / 2]);
    }
  }
}

TEST(Stats, UpperMedianThroughTheNetworksIsRankHalf) {
  std::mt19937 rng(2141);
  std::normal_distribution<double> g(0, 1);
  for (const size_t n : {21, 41}) {
    std::vector<double> v(n);
    for (double& x : v) x = g(rng);
    std::vector<double> s = v, w = v;
    std::sort(s.begin(), s.end());
    EXPECT_EQ(binocle::upper_median_inplace(w), s[n / 2]);
  }
}

TEST(Stats, MadScalesOfKnownSamples) {
  // |r| = 1, 2, 3, 4, 5: upper median 3.
  EXPECT_DOUBLE_EQ(binocle::robust_sigma({-1, 2, -3, 4, 5}), 3 * binocle::kMadToSigma);
  // About the median 3: deviations 2, 1, 0, 1, 7 -> upper median 1.
  EXPECT_DOUBLE_EQ(binocle::mad_sigma({1, 2, 3, 4, 10}), binocle::kMadToSigma);
  // About 0: 1, 2, 3, 4 -> the mean of the middle pair.
  EXPECT_DOUBLE_EQ(binocle::median_abs_deviation({1, -2, 3, -4}, 0), 2.5);
  // On a large Gaussian sample the scale is its sigma.
  std::mt19937 rng(3);
  std::normal_distribution<double> g(10, 2);
  std::vector<double> v(200000);
  for (double& x : v) x = g(rng);
  EXPECT_NEAR(binocle::mad_sigma(v), 2.0, 0.02);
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
