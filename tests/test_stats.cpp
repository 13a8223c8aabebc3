// The shared statistics: which element, even counts, quantile ranks, the k-th smallest by every
// path, and the one rule for empty input (NaN).
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "binocle/fit.hpp"
#include "binocle/stats.hpp"
#include "binocle/union_find.hpp"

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

// --- fit.hpp: lines, planes, small SPD solves ---

TEST(Fit, LineThroughExactPointsIsTheLine) {
  std::vector<double> x, y;
  for (int i = -3; i <= 7; ++i) x.push_back(0.5 * i), y.push_back(2.0 - 0.75 * (0.5 * i));
  const binocle::Line2 l = binocle::fit_line(x, y);
  EXPECT_NEAR(l.a, 2.0, 1e-12);
  EXPECT_NEAR(l.b, -0.75, 1e-12);
  EXPECT_NEAR(l.at(10), 2.0 - 7.5, 1e-11);
}

// Noisy points: the fit equals the closed-form least squares b = cov(x, y) / var(x) computed about
// the means (a different arithmetic), and recovers the true line within the noise's standard error.
TEST(Fit, LineThroughNoisyPointsIsTheLeastSquaresLine) {
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0, 0.1);
  std::vector<double> x, y;
  for (int i = 0; i < 400; ++i) x.push_back(0.05 * i), y.push_back(-1.0 + 0.3 * x.back() + noise(rng));
  double mx = 0, my = 0;
  for (size_t i = 0; i < x.size(); ++i) mx += x[i], my += y[i];
  mx /= double(x.size()), my /= double(y.size());
  double cxy = 0, cxx = 0;
  for (size_t i = 0; i < x.size(); ++i) cxy += (x[i] - mx) * (y[i] - my), cxx += (x[i] - mx) * (x[i] - mx);
  const binocle::Line2 l = binocle::fit_line(x, y);
  EXPECT_NEAR(l.b, cxy / cxx, 1e-12);
  EXPECT_NEAR(l.a, my - cxy / cxx * mx, 1e-12);
  const double se_b = 0.1 / std::sqrt(cxx);  // standard error of the slope
  EXPECT_NEAR(l.b, 0.3, 4 * se_b);
}

TEST(Fit, WeightedLineSumsEqualRepeatedPoints) {
  binocle::LineSums w, r;
  const double xs[] = {0, 1, 2, 3}, ys[] = {1, 2.5, 2.9, 4.2};
  const int mult[] = {1, 3, 2, 1};
  for (int i = 0; i < 4; ++i) {
    w.add(xs[i], ys[i], mult[i]);
    for (int k = 0; k < mult[i]; ++k) r.add(xs[i], ys[i]);
  }
  EXPECT_NEAR(w.slope(), r.slope(), 1e-12);
  EXPECT_NEAR(w.intercept(w.slope()), r.intercept(r.slope()), 1e-12);
}

TEST(Fit, DegenerateLineIsFlatThroughTheMeanAndEmptyIsNan) {
  const binocle::Line2 l = binocle::fit_line({2, 2, 2}, {1, 2, 6});
  EXPECT_EQ(l.b, 0);
  EXPECT_DOUBLE_EQ(l.a, 3);
  EXPECT_TRUE(std::isnan(binocle::fit_line({}, {}).a));
}

TEST(Fit, PlaneThroughExactPointsIsThePlane) {
  const cv::Vec3d n = cv::normalize(cv::Vec3d(0.2, -0.9, 0.4));
  const double d = 1500;  // n . X = d
  cv::Vec3d e1 = cv::normalize(n.cross(cv::Vec3d(1, 0, 0))), e2 = n.cross(e1);
  std::vector<cv::Vec3d> pts;
  for (int i = 0; i < 7; ++i)
    for (int j = 0; j < 5; ++j) pts.push_back(d * n + (100.0 * i - 300) * e1 + (80.0 * j * j - 50) * e2);
  const auto f = binocle::fit_plane_pca(pts);
  ASSERT_TRUE(f);
  EXPECT_NEAR(std::abs(f->normal.dot(n)), 1.0, 1e-12);
  for (const auto& p : pts) EXPECT_NEAR(f->normal.dot(p - f->centroid), 0.0, 1e-9);
  EXPECT_NEAR(std::abs(f->normal.dot(f->centroid)), d, 1e-9);
  EXPECT_NEAR(f->spread[2], 0.0, 1e-6);
  EXPECT_GT(f->spread[1], 1e3);
  std::vector<cv::Point3d> p3(pts.begin(), pts.end());
  EXPECT_NEAR(std::abs(binocle::fit_plane_pca(p3)->normal.dot(n)), 1.0, 1e-12);
  EXPECT_FALSE(binocle::fit_plane_pca(std::vector<cv::Vec3d>(pts.begin(), pts.begin() + 2)));
}

TEST(Fit, SpdSolveRecoversAKnownSolution) {
  Eigen::Matrix<double, 5, 5> M;
  M << 4, 1, 0, 0.5, 0, 1, 5, 1, 0, 0.2, 0, 1, 6, 1, 0, 0.5, 0, 1, 3, 1, 0, 0.2, 0, 1, 7;  // SPD (diagonally dominant)
  Eigen::Matrix<double, 5, 1> x;
  x << 1, -2, 0.5, 3, -1;
  const auto s = binocle::solve_spd(M, Eigen::Matrix<double, 5, 1>(M * x));
  ASSERT_TRUE(s);
  EXPECT_LT((*s - x).norm(), 1e-12);
  Eigen::Matrix3d A;
  A << 2, 1, 0, 1, 3, 1, 0, 1, 4;
  Eigen::Matrix<double, 3, 2> X;
  X << 1, 0, 2, 1, -1, 5;
  const auto S = binocle::solve_spd(A, Eigen::Matrix<double, 3, 2>(A * X));
  ASSERT_TRUE(S);
  EXPECT_LT((*S - X).norm(), 1e-12);
  Eigen::Matrix3d singular;
  singular << 1, 1, 0, 1, 1, 0, 0, 0, 1;  // rank 2
  EXPECT_FALSE(binocle::solve_spd(singular, Eigen::Vector3d(1, 2, 3)));
  Eigen::Matrix3d indefinite;
  indefinite << 1, 2, 0, 2, 1, 0, 0, 0, 1;
  EXPECT_FALSE(binocle::solve_spd(indefinite, Eigen::Vector3d(1, 2, 3)));
}

// --- union_find.hpp ---

TEST(UnionFind, ComponentsAndTheirSmallestRoots) {
  std::vector<int> storage;
  binocle::UnionFind uf(storage, 10);
  uf.unite(7, 3);
  uf.unite(3, 9);
  uf.unite(1, 4);
  uf.unite(8, 4);
  uf.unite(9, 9);
  // {3, 7, 9} {1, 4, 8} and singletons 0, 2, 5, 6
  for (int i : {3, 7, 9}) EXPECT_EQ(uf.find(i), 3);
  for (int i : {1, 4, 8}) EXPECT_EQ(uf.find(i), 1);
  for (int i : {0, 2, 5, 6}) EXPECT_EQ(uf.find(i), i);
  uf.unite(9, 8);
  for (int i : {1, 3, 4, 7, 8, 9}) EXPECT_EQ(uf.find(i), 1);
  // A storage reused for a second forest starts fresh.
  binocle::UnionFind again(storage, 4);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(again.find(i), i);
}

// A chain of 2000 unions against components counted by a flood over the same edges.
TEST(UnionFind, MatchesAFloodFillOnRandomEdges) {
  std::mt19937 rng(5);
  const int n = 2000;
  std::uniform_int_distribution<int> pick(0, n - 1);
  std::vector<std::pair<int, int>> edges;
  for (int e = 0; e < 1500; ++e) edges.emplace_back(pick(rng), pick(rng));
  std::vector<int> storage;
  binocle::UnionFind uf(storage, n);
  for (auto [a, b] : edges) uf.unite(a, b);
  std::vector<std::vector<int>> adj(n);
  for (auto [a, b] : edges) adj[size_t(a)].push_back(b), adj[size_t(b)].push_back(a);
  std::vector<int> comp(n, -1);
  for (int s = 0; s < n; ++s) {
    if (comp[size_t(s)] >= 0) continue;
    std::vector<int> stack{s};
    comp[size_t(s)] = s;  // s is the smallest unvisited member: the component's smallest
    while (!stack.empty()) {
      const int x = stack.back();
      stack.pop_back();
      for (int y : adj[size_t(x)])
        if (comp[size_t(y)] < 0) comp[size_t(y)] = s, stack.push_back(y);
    }
  }
  for (int i = 0; i < n; ++i) ASSERT_EQ(uf.find(i), comp[size_t(i)]) << i;
}
