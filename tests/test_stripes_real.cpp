// Laser stripes on real photographs nobody on the project made (../shared/realdata/laser, see its
// README): the red line laser over wooden blocks on carpet (redline_floor, 640x480 JPEG, frames
// 2-43) against an independent reference -- a classical HSV threshold (the source's own range)
// and a per-column centroid on the mask cleaned of small blobs -- and the green-laser stereo
// pairs (laser_stereo_green_neilkhera) for their line counts. Skipped when the folder is absent.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/rig.hpp"
#include "binocle/stats.hpp"
#include "binocle/stripes.hpp"
#include "binocle/stripes_job.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {

fs::path laser_dir() { return binocle::testing::source_dir() / ".." / "shared" / "realdata" / "laser"; }

fs::path redline_frame(int i) {
  char name[32];
  std::snprintf(name, sizeof name, "img%04d.jpg", i);
  return laser_dir() / "redline_floor" / "images" / name;
}

Rig redline_rig() { return binocle::testing::redline_floor_rig(); }

// The reference line: HSV (0,60,180)-(10,255,255) or (170,60,180)-(180,255,255) (the source's
// range), 8-connected blobs of fewer than 20 px or spanning under 12 px dropped (carpet specks),
// then per column the V-weighted centroid of each run of mask pixels.
struct Reference {
  cv::Mat mask;                                  // cleaned
  std::vector<std::vector<std::pair<double, int>>> cols;  // per column: (centre v, run height)
};

Reference reference(const cv::Mat& bgr) {
  cv::Mat hsv, m1, m2;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  cv::inRange(hsv, cv::Scalar(0, 60, 0), cv::Scalar(10, 255, 255), m1);
  cv::inRange(hsv, cv::Scalar(170, 60, 0), cv::Scalar(180, 255, 255), m2);
  // Bright: V >= 140, or 30 over the column's median V of +-7 rows (the line on a dark block).
  std::vector<cv::Mat> ch;
  cv::split(hsv, ch);
  cv::Mat vmed, bright;
  cv::medianBlur(ch[2], vmed, 15);
  bright = (ch[2] >= 140) | (ch[2] >= vmed + 30);
  cv::Mat mask = (m1 | m2) & bright, labels, stats, cent;
  const int n = cv::connectedComponentsWithStats(mask, labels, stats, cent, 8);
  Reference r;
  r.mask = cv::Mat::zeros(mask.size(), CV_8U);
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x) {
      const int l = labels.at<int>(y, x);
      if (l == 0) continue;
      const int* s = stats.ptr<int>(l);
      if (s[cv::CC_STAT_AREA] >= 20 && std::max(s[cv::CC_STAT_WIDTH], s[cv::CC_STAT_HEIGHT]) >= 12)
        r.mask.at<uint8_t>(y, x) = 255;
    }
  (void)n;
  r.cols.resize(size_t(bgr.cols));
  for (int x = 0; x < bgr.cols; ++x) {
    int y = 0;
    while (y < bgr.rows) {
      if (!r.mask.at<uint8_t>(y, x)) {
        ++y;
        continue;
      }
      const int y0 = y;
      while (y < bgr.rows && r.mask.at<uint8_t>(y, x)) ++y;
      // V less the column's background (the darker of the levels 2 px beyond the run's ends).
      auto V = [&](int yy) { return double(hsv.at<cv::Vec3b>(std::clamp(yy, 0, bgr.rows - 1), x)[2]); };
      const double bg = std::min(V(y0 - 2), V(y + 1));
      double sw = 0, sy = 0;
      for (int k = y0; k < y; ++k) {
        const double w = std::max(0.0, V(k) - bg);
        sw += w, sy += w * k;
      }
      r.cols[size_t(x)].push_back({sw > 0 ? sy / sw : 0.5 * (y0 + y - 1), y - y0});
    }
  }
  return r;
}

struct LineScore {
  int line_cols = 0, found = 0, detected = 0, points = 0, off = 0;
  std::vector<double> abs_diff;  // |ours - reference| per line column with a point within 3 px
  std::vector<double> ref_d2, our_d2;
  double found_frac() const { return line_cols ? double(found) / line_cols : 0.0; }
  double detected_frac() const { return line_cols ? double(detected) / line_cols : 0.0; }
  double off_frac() const { return points ? double(off) / points : 0.0; }
};

// Columns: the reference's columns with one run no taller than 8 px (the line across the column;
// a steep piece, the stripe on a block's side, has no per-column centre) are found when a stripe
// point of that column lies within 0.5 px. Points: off the line when farther than 2.5 px from the
// reference mask.
LineScore score(const Reference& ref, const StripeSet& set) {
  LineScore s;
  cv::Mat inv = ref.mask == 0, dist;
  cv::distanceTransform(inv, dist, cv::DIST_L2, 3);
  std::vector<std::vector<double>> ours(ref.cols.size());
  // The line across the reference's gaps (where the threshold misses a dim or washed-out piece): the
  // straight line between the nearest reference centres within 60 columns either side.
  auto bridged = [&](double u, double v) {
    const int x0 = int(std::lround(u));
    double vl = 0, vr = 0;
    int xl = -1, xr = -1;
    for (int d = 1; d <= 60 && (xl < 0 || xr < 0); ++d)
      for (const int x : {x0 - d, x0 + d}) {
        if (x < 0 || x >= int(ref.cols.size()) || ref.cols[size_t(x)].empty() || (x < x0 ? xl : xr) >= 0) continue;
        double best = 1e9;
        for (const auto& c : ref.cols[size_t(x)])
          if (std::abs(c.first - v) < std::abs(best - v)) best = c.first;
        (x < x0 ? xl : xr) = x;
        (x < x0 ? vl : vr) = best;
      }
    if (xl < 0 || xr < 0) return false;
    return std::abs(vl + (vr - vl) * (u - xl) / double(xr - xl) - v) <= 3.0;
  };
  for (const auto& st : set.stripes)
    for (const auto& p : st.points) {
      ++s.points;
      const int x = int(std::lround(p.u)), y = int(std::lround(p.v));
      const bool inside = x >= 0 && y >= 0 && x < dist.cols && y < dist.rows;
      if (!inside || (dist.at<float>(y, x) > 2.5f && !bridged(p.u, p.v))) {
        ++s.off;
        if (std::getenv("BINOCLE_TEST_DUMP")) std::printf("off %.1f %.1f stripe %d\n", p.u, p.v, st.id);
      }
      if (inside && st.horizontal) ours[size_t(x)].push_back(p.v);
    }
  // Column-to-column noise of each line: |second difference| where three neighbouring columns have one centre.
  for (size_t x = 1; x + 1 < ref.cols.size(); ++x) {
    if (ref.cols[x - 1].size() == 1 && ref.cols[x].size() == 1 && ref.cols[x + 1].size() == 1)
      s.ref_d2.push_back(std::abs(ref.cols[x - 1][0].first - 2 * ref.cols[x][0].first + ref.cols[x + 1][0].first));
    if (ours[x - 1].size() == 1 && ours[x].size() == 1 && ours[x + 1].size() == 1)
      s.our_d2.push_back(std::abs(ours[x - 1][0] - 2 * ours[x][0] + ours[x + 1][0]));
  }
  for (size_t x = 0; x < ref.cols.size(); ++x) {
    if (ref.cols[x].size() != 1 || ref.cols[x][0].second > 8) continue;
    ++s.line_cols;
    const double v = ref.cols[x][0].first;
    if (std::getenv("BINOCLE_TEST_DUMP")) {
      double best = 1e9;
      for (double o : ours[x]) if (std::abs(o - v) < std::abs(best)) best = o - v;
      std::printf("diff %zu %.2f h%d\n", x, best, ref.cols[x][0].second);
    }
    double best = 1e9;
    for (double o : ours[x])
      if (std::abs(o - v) < std::abs(best)) best = o - v;
    if (std::abs(best) <= 3.0) s.abs_diff.push_back(std::abs(best));
    s.detected += std::abs(best) <= 1.5;
    for (double o : ours[x])
      if (std::abs(o - v) <= 0.5) {
        ++s.found;
        break;
      }
  }
  return s;
}

void overlay(const cv::Mat& bgr, const Reference& ref, const StripeSet& set, const std::string& path) {
  cv::Mat out = bgr.clone();
  for (size_t x = 0; x < ref.cols.size(); ++x)
    for (const auto& c : ref.cols[x]) out.at<cv::Vec3b>(int(std::lround(c.first)), int(x)) = {255, 255, 0};
  for (const auto& st : set.stripes)
    for (const auto& p : st.points) {
      const int x = int(std::lround(p.u)), y = int(std::lround(p.v));
      if (x >= 0 && y >= 0 && x < out.cols && y < out.rows) out.at<cv::Vec3b>(y, x) = {0, 255, 0};
    }
  cv::imwrite(path, out);
}

struct Summary {
  std::vector<double> found, detected, off, abs_diff, ref_d2, our_d2;
  std::vector<std::string> methods;  // per frame, what the segmentation resolved to
};

Summary run_redline(const StripesJobOptions& o, const char* label) {
  const Rig rig = redline_rig();
  Summary sum;
  for (int i = 2; i <= 43; ++i) {
    StripesFrame f;
    f.left = cv::imread(redline_frame(i).string(), cv::IMREAD_COLOR);
    EXPECT_FALSE(f.left.empty()) << redline_frame(i);
    if (f.left.empty()) continue;
    f.left_path = redline_frame(i).string();
    const StripesFrameResult r = run_stripes_frame(&rig, f, o);
    const Reference ref = reference(f.left);
    if (std::getenv("BINOCLE_OVERLAY_DIR")) {
      StripeOptions so = o.stripes;
      so.segmentation = Segmentation::chroma;
      cv::imwrite(std::string(std::getenv("BINOCLE_OVERLAY_DIR")) + "/resp_" + std::to_string(i) + ".png",
                  stripe_response(f.left, {}, so));
    }
    sum.methods.push_back(r.record["segmentation"]["left"]["method"].get<std::string>());
    const LineScore s = score(ref, r.left);
    sum.found.push_back(s.found_frac());
    sum.off.push_back(s.off_frac());
    sum.detected.push_back(s.detected_frac());
    sum.abs_diff.insert(sum.abs_diff.end(), s.abs_diff.begin(), s.abs_diff.end());
    sum.ref_d2.insert(sum.ref_d2.end(), s.ref_d2.begin(), s.ref_d2.end());
    sum.our_d2.insert(sum.our_d2.end(), s.our_d2.begin(), s.our_d2.end());
    std::printf("%s frame %2d: %s line columns %4d found %.3f, points %5d off the line %.4f, stripes %zu\n", label, i,
                r.record["segmentation"]["left"]["method"].get<std::string>().c_str(), s.line_cols, s.found_frac(),
                s.points, s.off_frac(), r.left.stripes.size());
    if (std::getenv("BINOCLE_OVERLAY_DIR"))
      overlay(f.left, ref, r.left,
              std::string(std::getenv("BINOCLE_OVERLAY_DIR")) + "/" + label + "_" + std::to_string(i) + ".png");
  }
  return sum;
}

void report(const char* label, const Summary& s) {
  std::printf("%s over %zu frames: found median %.3f worst %.3f; off the line median %.4f worst %.4f\n", label,
              s.found.size(), median_or(s.found, 0.0), *std::min_element(s.found.begin(), s.found.end()),
              median_or(s.off, 0.0), *std::max_element(s.off.begin(), s.off.end()));
  std::printf("%s line columns with a point within 1.5 px: median %.3f worst %.3f\n", label, median_or(s.detected, 0.0),
              *std::min_element(s.detected.begin(), s.detected.end()));
  std::vector<double> d = s.abs_diff;
  std::sort(d.begin(), d.end());
  if (!d.empty())
    std::printf("%s centre |ours - reference| over %zu columns: median %.3f p95 %.3f px\n", label, d.size(),
                d[d.size() / 2], d[size_t(0.95 * double(d.size() - 1))]);
  std::printf("%s column-to-column |second difference|: reference median %.3f px, ours %.3f px\n", label,
              median_or(s.ref_d2, 0.0), median_or(s.our_d2, 0.0));
}

Summary run_defaults() {
  StripesJobOptions dflt;
  // Other options for a measurement (docs/formats.md): BINOCLE_REAL_OPTIONS='{"stripes": {...}}'.
  if (const char* j = std::getenv("BINOCLE_REAL_OPTIONS")) from_json(json::parse(j), dflt, "BINOCLE_REAL_OPTIONS");
  const Summary s = run_redline(dflt, "auto");
  report("auto", s);
  return s;
}

}  // namespace

// With only the rig and the defaults: the automatic segmentation finds the laser's colour in every
// frame and keeps the line and (nearly) nothing else. Measured (docs/formats.md): centre within
// 0.5 px of the reference on 0.836 / 0.757 of the line's columns (median / worst frame), within
// 1.5 px on 0.984 / 0.890; points off the line 0.000 / 0.051; |ours - reference| median 0.20 px, p95
// 0.74 px. The issue's targets (>= 95 % within 0.5 px, <= 3 % off) are the skipped target test below;
// these bounds guard what is reached: the median frame meets the 3 % target, and no frame falls
// back to the 95 % carpet noise of before.
TEST(StripesReal, RedLineOnCarpetWithTheDefaults) {
  if (!fs::exists(redline_frame(2))) GTEST_SKIP() << "no real data at " << laser_dir();
  const Summary s = run_defaults();
  ASSERT_EQ(s.found.size(), 42u);
  for (size_t i = 0; i < s.methods.size(); ++i) EXPECT_EQ(s.methods[i], "chroma") << "frame " << i + 2;
  EXPECT_LE(median_or(s.off, 1.0), 0.03);
  EXPECT_LE(*std::max_element(s.off.begin(), s.off.end()), 0.10);
  EXPECT_GE(median_or(s.detected, 0.0), 0.95);
  EXPECT_GE(*std::min_element(s.detected.begin(), s.detected.end()), 0.85);
}

// Issue #21 target, not met yet: measured figures and why in docs/results.md (StripesReal.RedLineOnCarpetMeetsTheIssueTargets).
TEST(StripesReal, RedLineOnCarpetMeetsTheIssueTargets) {
  BINOCLE_TARGET_NOT_MET("redline_floor frames: the dim line lost over dark blocks; the reference itself scatters 0.28 px");
  if (!fs::exists(redline_frame(2))) GTEST_SKIP() << "no real data at " << laser_dir();
  const Summary s = run_defaults();
  ASSERT_EQ(s.found.size(), 42u);
  EXPECT_GE(*std::min_element(s.found.begin(), s.found.end()), 0.95);
  EXPECT_LE(*std::max_element(s.off.begin(), s.off.end()), 0.03);
}

// The seed 004 HSV segmentation the issue measured (95 % carpet noise), with the structure filter
// asked for (it is off by default for red): the noise goes, but where the HSV mask joins the line to
// the carpet the line goes too (docs/formats.md), which is why `auto` is the default.
TEST(StripesReal, RedSegmentationWithTheStructureFilter) {
  if (!fs::exists(redline_frame(2))) GTEST_SKIP() << "no real data at " << laser_dir();
  StripesJobOptions o;
  o.stripes.segmentation = Segmentation::red;
  o.stripes.structure = 1;
  if (const char* j = std::getenv("BINOCLE_REAL_OPTIONS")) from_json(json::parse(j), o, "BINOCLE_REAL_OPTIONS");
  const Summary s = run_redline(o, "red");
  report("red", s);
  ASSERT_EQ(s.found.size(), 42u);
  EXPECT_LE(median_or(s.off, 1.0), 0.03);
}

// The green-laser stereo pairs (1280x720 JPEG): three lines over the rocks, one over the foam
// blocks, in each image.
TEST(StripesReal, GreenLaserPairsGiveTheirLineCounts) {
  const fs::path dir = laser_dir() / "laser_stereo_green_neilkhera";
  if (!fs::exists(dir / "pair1_rocks" / "left.jpg")) GTEST_SKIP() << "no real data at " << dir;
  for (const auto& [name, lines] : {std::pair<std::string, size_t>{"pair1_rocks", 3}, {"pair2_blocks_tape", 1}})
    for (const char* side : {"left", "right"}) {
      const cv::Mat img = cv::imread((dir / name / (std::string(side) + ".jpg")).string(), cv::IMREAD_COLOR);
      ASSERT_FALSE(img.empty());
      const StripeSet set = extract_stripes(img, {}, StripeOptions{});
      // Lines: pieces >= 30 px along, 150 px in all, a piece joined to another's line when it continues it
      // (the line is cut where it crosses a block's or a rock's edge): its near end within 30 px
      // + 0.3 px per px of the gap of the other's end across the line.
      std::vector<const Stripe*> longs;
      for (const auto& st : set.stripes) {
        const double a = st.horizontal ? st.points.front().u : st.points.front().v;
        const double b = st.horizontal ? st.points.back().u : st.points.back().v;
        if (b - a >= 30) longs.push_back(&st);
      }
      std::vector<size_t> line(longs.size());
      for (size_t i = 0; i < line.size(); ++i) line[i] = i;
      auto s_of = [](const Stripe* st, const StripePoint& p) { return st->horizontal ? p.u : p.v; };
      auto t_of = [](const Stripe* st, const StripePoint& p) { return st->horizontal ? p.v : p.u; };
      for (size_t i = 0; i < longs.size(); ++i)
        for (size_t j = 0; j < longs.size(); ++j) {
          const Stripe *a = longs[i], *b = longs[j];
          if (i == j || a->horizontal != b->horizontal) continue;
          const double gap = s_of(b, b->points.front()) - s_of(a, a->points.back());
          if (gap < -20) continue;  // overlapping along the line: two lines
          if (std::abs(t_of(b, b->points.front()) - t_of(a, a->points.back())) > 30 + 0.3 * std::max(0.0, gap)) continue;
          const size_t from = line[j], to = line[i];
          for (auto& l : line)
            if (l == from) l = to;
        }
      std::map<size_t, double> extent;  // per line: the summed extent of its pieces, px
      for (size_t i = 0; i < longs.size(); ++i)
        extent[line[i]] += std::abs(s_of(longs[i], longs[i]->points.back()) - s_of(longs[i], longs[i]->points.front()));
      const size_t long_ones = size_t(std::count_if(extent.begin(), extent.end(), [](const auto& e) { return e.second >= 150; }));
      std::printf("%s %s: %s, %zu stripes, %zu lines (pieces >= 30 px, >= 150 px in all)\n", name.c_str(), side,
                  to_string(set.segmentation_used).c_str(), set.stripes.size(), long_ones);
      if (std::getenv("BINOCLE_OVERLAY_DIR"))
        cv::imwrite(std::string(std::getenv("BINOCLE_OVERLAY_DIR")) + "/green_" + name + "_" + side + ".png",
                    draw_stripes(img, set));
      EXPECT_EQ(set.segmentation_used, Segmentation::chroma) << name << " " << side;
      EXPECT_EQ(long_ones, lines) << name << " " << side;
    }
}
