// Our matcher (default and each preset) beside tuned OpenCV SGBM-3WAY and SGBM + ximgproc's WLS filter on
// the real pairs with ground truth: every pair of ../shared/realdata/stereo and Aloe (opencv-doc), all
// methods in one run with the same threads. A plain program (no Google Benchmark):
//
//   build/bin/bench_realdata [--data DIR] [--json FILE] [--repeat N] [--threads N] [--pairs a,b] [--methods a,b]
//                            [--variant 'NAME={"ad_cap": 40}' ...]
//   build/bin/bench_realdata --ablate [--base JSON] [--drawn WORK/boxes] [--skip-rules] [--variant ...] [--pairs a,b]
//
// A --variant is ours with the JSON's options (DisparityOptions::from_json keys) over the defaults, measured
// beside the others (to try a change on all pairs before keeping it).
// Per pair and method: bad-1/2/4 and KITTI D1 on valid-only pixels, on all truth pixels (unfilled and after
// the KITTI devkit's row fill, fill_invalid_rowwise) and on non-occluded pixels (visible_in_right: the
// truth's match is visible in the right view, from the truth itself), density, the median wall time of
// the matching call over --repeat runs after a warm-up, the bad-2 split by cause, and the ratios to tuned
// SGBM with their means over the pairs. docs/notes/stereo-realdata.md has the figures and how they were run.
// --ablate: for each rule of our default pipeline (over --base's options), the same run with only that rule
// off, and what the rule removes / moves on the pixels whose truth is visible in the right view (compare_rule),
// on the real pairs and on the drawn scenes kept by `bench_robustness --stages boxes --keep --work WORK`
// (--drawn WORK/boxes: each draw's rectified pair, its truth and its visible / material maps).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <sstream>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/disparity.hpp"
#include "binocle/disparity_eval.hpp"
#include "testing.hpp"

using namespace binocle;

namespace {

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

struct Output {
  cv::Mat disparity, filled;  // filled: the method's own fill (empty: it has none)
};
struct Method {
  std::string name;
  std::function<Output(const GroundTruthPair&, int threads)> run;
};

DisparityOptions with_range(DisparityOptions o, const GroundTruthPair& p, int threads) {
  o.max_disp = p.max_disp;
  o.threads = threads;
  return o;
}

// Ours with its own fill (DisparityOptions::fill, as binocle-disparity --fill).
auto ours(const DisparityOptions& preset) {
  return [preset](const GroundTruthPair& p, int threads) {
    DisparityOptions o = with_range(preset, p, threads);
    o.fill = true;
    DisparityResult r = compute_disparity(p.left, p.right, o);
    return Output{r.disparity, r.filled};
  };
}

std::vector<Method> all_methods() {
  DisparityOptions sgbm;
  sgbm.method = DisparityMethod::sgbm;  // its defaults are the tuned settings of issue 4
  return {
      {"tuned-sgbm",
       [sgbm](const GroundTruthPair& p, int threads) {
         return Output{compute_disparity(p.left, p.right, with_range(sgbm, p, threads)).disparity, {}};
       }},
      {"sgbm-wls",
       [sgbm](const GroundTruthPair& p, int threads) {
         return Output{sgbm_wls_disparity(p.left, p.right, with_range(sgbm, p, threads)), {}};
       }},
      {"ours", ours(DisparityOptions{})},
      {"ours-accurate", ours(accurate_preset())},
      {"ours-realtime", ours(realtime_preset())},
  };
}

struct Row {
  double time_ms = 0;
  StereoScores all, filled, own_filled, noc;  // own_filled: the method's own fill, else = filled
  CauseSplit causes, causes_filled;
};

double ratio(double a, double b) { return b > 0 ? a / b : (a > 0 ? INFINITY : 1.0); }

std::string machine() {
  std::ifstream cpu("/proc/cpuinfo");
  std::string line, model = "?";
  while (std::getline(cpu, line))
    if (line.rfind("model name", 0) == 0) {
      model = line.substr(line.find(':') + 2);
      break;
    }
  char host[256] = "?";
  gethostname(host, sizeof host - 1);
  return std::string(host) + ", " + model + ", " + std::to_string(cv::getNumberOfCPUs()) + " CPUs";
}


// The rules of our pipeline, each switched off alone (uniqueness has no "off": 1 % is the smallest margin).
bool g_skip_rules = false;  // --skip-rules: the drawn figures of the defaults and --variants only
const std::vector<std::pair<std::string, json>>& ablation_rules() {
  static const std::vector<std::pair<std::string, json>> none;
  if (g_skip_rules) return none;
  static const std::vector<std::pair<std::string, json>> rules = {
      {"uniqueness 5->1%", {{"uniqueness", 1}}},
      {"left-right check", {{"lr_check", false}}},
      {"texture rules (both)", {{"min_texture", 0}}},
      {"flat-confidence rule", {{"flat_min_confidence", 0}}},
      {"speckle filter", {{"speckle_window", 0}}},
      {"3x3 median", {{"median", false}}},
      {"sub-pixel (-> none)", {{"subpixel", "none"}}},
      {"all of the above", {{"uniqueness", 1}, {"lr_check", false}, {"min_texture", 0}, {"speckle_window", 0},
                            {"median", false}, {"subpixel", "none"}}},
  };
  return rules;
}

// A pair to ablate on: the masks say which known pixels count (visible in the right view), and for the
// drawn scenes which of them are textureless (material 2).
struct AblationPair {
  GroundTruthPair pair;
  cv::Mat visible, textureless, material1;  // CV_8U 255; textureless / material1 (textured) drawn only
  bool drawn = false;
};

// A draw kept by bench_robustness (WORK/boxes/K): the rectified pair the pipeline matched, the truth maps
// and the search range it used (the largest true disparity rounded up to 16, at least 64).
std::optional<AblationPair> read_drawn(const fs::path& dir) {
  const fs::path truth = dir / "truth" / "000000_disp.pfm";
  const fs::path left = dir / "rect" / "left" / "000000.png", right = dir / "rect" / "right" / "000000.png";
  if (!fs::exists(truth) || !fs::exists(left) || !fs::exists(right)) return std::nullopt;
  AblationPair a;
  a.drawn = true;
  a.pair.name = "draw " + dir.filename().string();
  a.pair.left = read_image(left, cv::IMREAD_GRAYSCALE);
  a.pair.right = read_image(right, cv::IMREAD_GRAYSCALE);
  a.pair.truth = read_pfm(truth);
  double hi = 0;
  cv::minMaxLoc(a.pair.truth, nullptr, &hi, nullptr, nullptr, a.pair.truth < 1e30f);
  a.pair.max_disp = std::max(64, int(std::ceil((hi + 1) / 16)) * 16);
  a.visible = read_image(dir / "truth" / "000000_visible.png", cv::IMREAD_GRAYSCALE) > 0;
  const cv::Mat material = read_image(dir / "truth" / "000000_material.png", cv::IMREAD_GRAYSCALE);
  a.textureless = material == 2;
  a.material1 = material == 1;
  return a;
}

// A drawn scene scored as bench_robustness scores the disparity stage: textured bad-1 (visible pixels of
// material 1 invalid or > 1 px off), textureless confident-wrong (material 2 answered > 1 px off), density
// of the visible pixels.
struct DrawnScore {
  long tex = 0, tex_bad = 0, flat = 0, flat_wrong = 0, visible = 0, valid = 0;
};
DrawnScore score_drawn(const cv::Mat& est, const AblationPair& a) {
  DrawnScore s;
  for (int y = 0; y < est.rows; ++y)
    for (int x = 0; x < est.cols; ++x) {
      const float g = a.pair.truth.at<float>(y, x), e = est.at<float>(y, x);
      if (!std::isfinite(g) || !a.visible.at<uint8_t>(y, x)) continue;
      const bool ok = std::isfinite(e) && e > 0, good = ok && std::abs(e - g) <= 1;
      ++s.visible;
      s.valid += ok;
      if (a.textureless.at<uint8_t>(y, x)) {
        ++s.flat;
        s.flat_wrong += ok && !good;
      } else if (a.material1.at<uint8_t>(y, x)) {
        ++s.tex;
        s.tex_bad += !good;
      }
    }
  return s;
}

// median / p95 / worst of per-draw figures (nearest rank), worst = the largest; `rate`: a figure whose low
// tail matters (density): median / p5 / smallest.
std::string spread(std::vector<double> v, bool rate = false) {
  if (v.empty()) return "-";
  std::sort(v.begin(), v.end());
  if (rate) std::reverse(v.begin(), v.end());
  const auto at = [&](double q) { return v[std::min(v.size() - 1, size_t(std::ceil(q * double(v.size()))) - (q > 0))]; };
  char buf[96];
  std::snprintf(buf, sizeof buf, "%6.2f %6.2f %6.2f", at(0.5), at(0.95), v.back());
  return buf;
}

int run_ablation(const std::vector<GroundTruthPair>& real, const fs::path& drawn_dir, const DisparityOptions& base,
                 const std::vector<std::pair<std::string, DisparityOptions>>& variants, int threads,
                 const std::string& json_path) {
  std::vector<AblationPair> pairs;
  for (const auto& p : real) pairs.push_back({p, visible_in_right(p.truth), {}, {}, false});
  if (!drawn_dir.empty()) {
    std::vector<fs::path> dirs;
    for (const auto& e : fs::directory_iterator(drawn_dir))
      if (e.is_directory()) dirs.push_back(e.path());
    std::sort(dirs.begin(), dirs.end());
    for (const auto& d : dirs)
      if (auto a = read_drawn(d)) pairs.push_back(std::move(*a));
  }
  const auto& rules = ablation_rules();
  // drawn: per configuration (defaults, each rule off, each --variant) the per-draw figures
  std::vector<std::string> configs{"defaults"};
  for (const auto& r : rules) configs.push_back("no " + r.first);
  for (const auto& v : variants) configs.push_back(v.first);
  std::map<std::string, std::vector<double>> bad1, ratio_sgbm, wrong, density;
  auto add_drawn = [&](const std::string& config, const cv::Mat& est, const AblationPair& a, const DrawnScore& peer) {
    const DrawnScore d = score_drawn(est, a);
    if (d.tex > 1000) bad1[config].push_back(100.0 * double(d.tex_bad) / double(d.tex));
    if (d.tex > 1000 && peer.tex_bad > 0) ratio_sgbm[config].push_back(double(d.tex_bad) / double(peer.tex_bad));
    if (d.flat > 1000) wrong[config].push_back(100.0 * double(d.flat_wrong) / double(d.flat));
    density[config].push_back(d.visible ? 100.0 * double(d.valid) / double(d.visible) : 0.0);
  };
  // group (real / drawn / drawn textureless) -> rule -> summed effect
  std::map<std::string, std::vector<RuleEffect>> sums;
  json jpairs = json::array();
  for (const auto& a : pairs) {
    DisparityOptions o = with_range(base, a.pair, threads);
    const cv::Mat with_all = compute_disparity(a.pair.left, a.pair.right, o).disparity;
    json jp{{"name", a.pair.name}, {"max_disp", o.max_disp}};
    const std::string group = a.drawn ? "drawn, visible" : "real, non-occluded";
    sums[group].resize(rules.size());
    DrawnScore peer;
    if (a.drawn) {
      sums["drawn, visible textureless"].resize(rules.size());
      DisparityOptions sgbm;
      sgbm.method = DisparityMethod::sgbm;
      peer = score_drawn(compute_disparity(a.pair.left, a.pair.right, with_range(sgbm, a.pair, threads)).disparity, a);
      add_drawn("tuned-sgbm", compute_disparity(a.pair.left, a.pair.right, with_range(sgbm, a.pair, threads)).disparity,
                a, peer);
      add_drawn("defaults", with_all, a, peer);
      for (const auto& [name, vo] : variants)
        add_drawn(name, compute_disparity(a.pair.left, a.pair.right, with_range(vo, a.pair, threads)).disparity, a, peer);
    }
    for (size_t k = 0; k < rules.size(); ++k) {
      json j = base.to_json();
      for (const auto& [key, v] : rules[k].second.items()) j[key] = v;
      const DisparityOptions off = with_range(DisparityOptions::from_json(j, rules[k].first), a.pair, threads);
      const cv::Mat without = compute_disparity(a.pair.left, a.pair.right, off).disparity;
      const RuleEffect e = compare_rule(with_all, without, a.pair.truth, 2.0, a.visible);
      sums[group][k] += e;
      jp["rules"][rules[k].first] = e.to_json();
      if (a.drawn) {
        add_drawn("no " + rules[k].first, without, a, peer);
        const RuleEffect t = compare_rule(with_all, without, a.pair.truth, 2.0, a.visible & a.textureless);
        sums["drawn, visible textureless"][k] += t;
        jp["rules_textureless"][rules[k].first] = t.to_json();
      }
    }
    jpairs.push_back(jp);
    std::fprintf(stderr, "bench_realdata: ablation %s done\n", a.pair.name.c_str());
  }
  std::printf("rule ablation, bad-2 threshold: what each rule of the pipeline does (the rest on), summed over the pairs\n");
  std::printf("%-28s %-20s | %9s %9s %7s | %9s %9s | %8s %8s | %9s\n", "group", "rule", "pixels", "rm-right",
              "rm-wrong", "add-right", "add-wrong", "fixed", "broken", "net bad2");
  json jsum = json::object();
  for (const auto& [group, effects] : sums)
    for (size_t k = 0; k < rules.size(); ++k) {
      const RuleEffect& e = effects[k];
      // the rule's net change of bad-2 on these pixels, percentage points (negative = the rule helps)
      const double net = 100.0 * double(e.removed_correct + e.broken + e.added_wrong - e.removed_wrong - e.fixed -
                                        e.added_correct) / double(std::max(1LL, e.pixels));
      std::printf("%-28s %-20s | %9lld %9lld %7lld | %9lld %9lld | %8lld %8lld | %+8.2f\n", group.c_str(),
                  rules[k].first.c_str(), e.pixels, e.removed_correct, e.removed_wrong, e.added_correct, e.added_wrong,
                  e.fixed, e.broken, net);
      jsum[group][rules[k].first] = e.to_json();
      jsum[group][rules[k].first]["net_bad2_points"] = net;
    }
  if (!density.empty()) {
    configs.insert(configs.begin(), "tuned-sgbm");
    std::printf("\ndrawn scenes (%zu): median / p95 / worst over the draws\n", density["defaults"].size());
    std::printf("%-28s | %-20s | %-20s | %-20s | %-20s\n", "configuration", "textured bad-1 %", "bad-1 / SGBM x",
                "textureless wrong %", "density % (med/p5/min)");
    for (const auto& c : configs) {
      std::printf("%-28s | %-20s | %-20s | %-20s | %-20s\n", c.c_str(), spread(bad1[c]).c_str(),
                  spread(ratio_sgbm[c]).c_str(), spread(wrong[c]).c_str(), spread(density[c], true).c_str());
    }
  }
  if (!json_path.empty())
    std::ofstream(json_path) << json{{"meta", {{"tool", "bench_realdata --ablate"}, {"base", base.to_json()}}},
                                     {"pairs", jpairs},
                                     {"sums", jsum}}
                                    .dump(2)
                             << "\n";
  return 0;
}

}  // namespace

int run(int argc, char** argv) {
  fs::path data = testing::source_dir() / ".." / "shared" / "realdata" / "stereo";
  std::string json_path, only_pairs, only_methods;
  int repeat = 3, threads = 2;
  std::vector<Method> variants;
  bool ablate = false;
  fs::path drawn;
  DisparityOptions base;
  std::vector<std::pair<std::string, DisparityOptions>> variant_options;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_realdata: error: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--data") data = value();
    else if (a == "--json") json_path = value();
    else if (a == "--repeat") repeat = std::max(1, std::stoi(value()));
    else if (a == "--threads") threads = std::max(1, std::stoi(value()));
    else if (a == "--pairs") only_pairs = value();
    else if (a == "--methods") only_methods = value();
    else if (a == "--ablate") ablate = true;
    else if (a == "--skip-rules") g_skip_rules = true;
    else if (a == "--drawn") drawn = value();
    else if (a == "--base") base = DisparityOptions::from_json(json::parse(value()), "--base");
    else if (a == "--variant") {
      const std::string v = value();
      const auto eq = v.find('=');
      if (eq == std::string::npos) {
        std::fprintf(stderr, "bench_realdata: error: --variant needs NAME=JSON\n");
        return 2;
      }
      try {
        const DisparityOptions o = DisparityOptions::from_json(json::parse(v.substr(eq + 1)), "--variant");
        variants.push_back({v.substr(0, eq), ours(o)});
        variant_options.push_back({v.substr(0, eq), o});
      } catch (const std::exception& e) {
        std::fprintf(stderr, "bench_realdata: error: --variant %s: %s\n", v.c_str(), e.what());
        return 2;
      }
    }
    else {
      std::fprintf(stderr,
                   "usage: bench_realdata [--data DIR] [--json FILE] [--repeat N] [--threads N] [--pairs a,b] "
                   "[--methods a,b] [--variant NAME=JSON ...] | --ablate [--base JSON] [--drawn WORK/boxes] [--skip-rules]\n");
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }

  std::vector<GroundTruthPair> pairs;
  if (fs::is_directory(data)) {
    std::vector<fs::path> dirs;
    for (const auto& e : fs::directory_iterator(data))
      if (e.is_directory() && fs::exists(e.path() / "left.png")) dirs.push_back(e.path());
    std::sort(dirs.begin(), dirs.end());
    for (const auto& d : dirs) {
      pairs.push_back(read_ground_truth_pair(d));
    }
  } else {
    std::fprintf(stderr, "bench_realdata: %s not found: real pairs skipped\n", data.string().c_str());
  }
  if (testing::have_opencv_data()) {
    const fs::path dir = testing::opencv_data_dir();
    GroundTruthPair a;
    a.name = "aloe";
    a.left = cv::imread((dir / "aloeL.jpg").string(), cv::IMREAD_GRAYSCALE);
    a.right = cv::imread((dir / "aloeR.jpg").string(), cv::IMREAD_GRAYSCALE);
    const cv::Mat gt = cv::imread((dir / "aloeGT.png").string(), cv::IMREAD_GRAYSCALE);  // value = px, 0 unknown
    gt.convertTo(a.truth, CV_32F);
    a.truth.setTo(INFINITY, gt == 0);
    a.max_disp = 224;  // as bench_disparity and tests/test_disparity.cpp
    pairs.push_back(std::move(a));
  }
  if (!only_pairs.empty()) {
    const auto keep = split_list(only_pairs);
    std::erase_if(pairs, [&](const GroundTruthPair& p) { return std::find(keep.begin(), keep.end(), p.name) == keep.end(); });
  }
  if (ablate) {
    cv::setNumThreads(threads);
    return run_ablation(pairs, drawn, base, variant_options, threads, json_path);
  }
  if (pairs.empty()) {
    std::fprintf(stderr, "bench_realdata: no pairs (data absent): nothing measured\n");
    return 0;
  }
  std::vector<Method> methods = all_methods();
  if (!only_methods.empty()) {
    auto keep = split_list(only_methods);
    keep.insert(keep.begin(), "tuned-sgbm");  // the peer of every ratio
    std::erase_if(methods, [&](const Method& m) { return std::find(keep.begin(), keep.end(), m.name) == keep.end(); });
  }
  for (const auto& v : variants) methods.push_back(v);
  cv::setNumThreads(threads);

  std::map<std::string, std::map<std::string, Row>> rows;  // pair -> method -> row
  for (const auto& p : pairs) {
    const cv::Mat visible = visible_in_right(p.truth);
    const cv::Mat causes = error_causes(p.truth, p.left, p.max_disp);
    for (const auto& m : methods) {
      Output out = m.run(p, threads);  // warm-up: buffers reused between calls
      std::vector<double> ms;
      for (int k = 0; k < repeat; ++k) {
        const auto t0 = std::chrono::steady_clock::now();
        out = m.run(p, threads);
        ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      }
      std::sort(ms.begin(), ms.end());
      Row r;
      r.time_ms = ms[ms.size() / 2];
      const cv::Mat& d = out.disparity;
      const cv::Mat filled = fill_invalid_rowwise(d);
      r.all = score_disparity(d, p.truth);
      r.filled = score_disparity(filled, p.truth);
      r.own_filled = out.filled.empty() ? r.filled : score_disparity(out.filled, p.truth);
      r.noc = score_disparity(d, p.truth, visible);
      r.causes = split_errors_by_cause(d, p.truth, causes, 2.0);
      r.causes_filled = split_errors_by_cause(out.filled.empty() ? filled : out.filled, p.truth, causes, 2.0);
      rows[p.name][m.name] = r;
      std::fprintf(stderr, "bench_realdata: %s %s %.0f ms\n", p.name.c_str(), m.name.c_str(), r.time_ms);
    }
  }

  // The table: percentages; ratios to tuned SGBM on the same pair. f- = after the devkit's row fill, o- = after
  // the method's own fill (ours: --fill; the others: the devkit's), the "filled" figure of issue 23.
  std::printf("%-20s %-14s | %5s %5s %5s %5s | %5s %5s | %5s %5s %5s %5s %5s %5s | %5s %7s | %5s %5s %5s %5s %5s %5s\n",
              "pair", "method", "f-b1", "f-b2", "f-b4", "f-D1", "o-b2", "o-D1", "bad2", "noc2", "val2", "valD1", "val1",
              "val4", "dens", "ms", "xf-b2", "xo-b2", "xnoc2", "xval2", "xo-D1", "xtime");
  struct Sum {
    double f2 = 0, o2 = 0, od1 = 0, noc2 = 0, val2 = 0, time = 0, worst_o2 = 0;
    double abs_f2 = 0, abs_o2 = 0, abs_od1 = 0, abs_noc2 = 0, abs_val2 = 0;
  };
  std::map<std::string, Sum> sums;
  json jpairs = json::array();
  for (const auto& p : pairs) {
    const Row& peer = rows[p.name]["tuned-sgbm"];
    json jp{{"name", p.name}, {"width", p.left.cols}, {"height", p.left.rows}, {"max_disp", p.max_disp}};
    for (const auto& m : methods) {
      const Row& r = rows[p.name][m.name];
      const double xf2 = ratio(r.filled.bad_all[1], peer.filled.bad_all[1]);
      const double xo2 = ratio(r.own_filled.bad_all[1], peer.own_filled.bad_all[1]);
      const double xnoc = ratio(r.noc.bad_all[1], peer.noc.bad_all[1]);
      const double xval = ratio(r.all.bad_valid[1], peer.all.bad_valid[1]);
      const double xd1 = ratio(r.own_filled.d1_all, peer.own_filled.d1_all);
      const double xt = ratio(r.time_ms, peer.time_ms);
      std::printf("%-20s %-14s | %5.2f %5.2f %5.2f %5.2f | %5.2f %5.2f | %5.2f %5.2f %5.2f %5.2f %5.2f %5.2f | %5.1f %7.1f | "
                  "%5.2f %5.2f %5.2f %5.2f %5.2f %5.2f\n",
                  p.name.c_str(), m.name.c_str(), 100 * r.filled.bad_all[0], 100 * r.filled.bad_all[1],
                  100 * r.filled.bad_all[2], 100 * r.filled.d1_all, 100 * r.own_filled.bad_all[1],
                  100 * r.own_filled.d1_all, 100 * r.all.bad_all[1], 100 * r.noc.bad_all[1], 100 * r.all.bad_valid[1],
                  100 * r.all.d1_valid, 100 * r.all.bad_valid[0], 100 * r.all.bad_valid[2], 100 * r.all.density,
                  r.time_ms, xf2, xo2, xnoc, xval, xd1, xt);
      Sum& s = sums[m.name];
      s.f2 += xf2;
      s.o2 += xo2;
      s.od1 += xd1;
      s.noc2 += xnoc;
      s.val2 += xval;
      s.time += xt;
      s.worst_o2 = std::max(s.worst_o2, xo2);
      s.abs_f2 += r.filled.bad_all[1];
      s.abs_o2 += r.own_filled.bad_all[1];
      s.abs_od1 += r.own_filled.d1_all;
      s.abs_noc2 += r.noc.bad_all[1];
      s.abs_val2 += r.all.bad_valid[1];
      jp["methods"][m.name] = json{{"time_ms", r.time_ms},
                                   {"unfilled", r.all.to_json()},
                                   {"devkit_filled", r.filled.to_json()},
                                   {"own_filled", r.own_filled.to_json()},
                                   {"noc", r.noc.to_json()},
                                   {"bad2_by_cause", r.causes.to_json()},
                                   {"bad2_own_filled_by_cause", r.causes_filled.to_json()},
                                   {"ratio_to_tuned_sgbm",
                                    {{"bad2_devkit_filled", xf2}, {"bad2_own_filled", xo2}, {"bad2_noc", xnoc},
                                     {"bad2_valid", xval}, {"d1_own_filled", xd1}, {"time", xt}}}};
    }
    jpairs.push_back(jp);
  }
  const double n = double(pairs.size());
  std::printf("\nmeans over %zu pairs (ratios to tuned SGBM per pair, then their mean; worst = largest o-b2 ratio)\n",
              pairs.size());
  std::printf("%-14s | %6s %6s %6s %6s %6s | %6s %6s %6s %6s %6s %6s %6s\n", "method", "f-b2", "o-b2", "o-D1", "noc2",
              "val2", "xf-b2", "xo-b2", "worst", "xnoc2", "xval2", "xo-D1", "xtime");
  json jmeans = json::object();
  for (const auto& m : methods) {
    const Sum& s = sums[m.name];
    std::printf("%-14s | %6.2f %6.2f %6.2f %6.2f %6.2f | %6.2f %6.2f %6.2f %6.2f %6.2f %6.2f %6.2f\n", m.name.c_str(),
                100 * s.abs_f2 / n, 100 * s.abs_o2 / n, 100 * s.abs_od1 / n, 100 * s.abs_noc2 / n,
                100 * s.abs_val2 / n, s.f2 / n, s.o2 / n, s.worst_o2, s.noc2 / n, s.val2 / n, s.od1 / n, s.time / n);
    jmeans[m.name] = json{{"bad2_devkit_filled", s.abs_f2 / n},  {"bad2_own_filled", s.abs_o2 / n},
                          {"d1_own_filled", s.abs_od1 / n},      {"bad2_noc", s.abs_noc2 / n},
                          {"bad2_valid", s.abs_val2 / n},        {"ratio_bad2_devkit_filled", s.f2 / n},
                          {"ratio_bad2_own_filled", s.o2 / n},   {"worst_ratio_bad2_own_filled", s.worst_o2},
                          {"ratio_bad2_noc", s.noc2 / n},        {"ratio_bad2_valid", s.val2 / n},
                          {"ratio_d1_own_filled", s.od1 / n},    {"ratio_time", s.time / n}};
  }
  // Where ours loses bad-2 (unfilled and filled), summed over the pairs.
  std::printf("\nbad-2 by cause, summed over the pairs: bad / pixels (%% of that cause), unfilled ; own-filled\n");
  for (const auto& m : methods) {
    CauseSplit tot, totf;
    for (const auto& p : pairs)
      for (int k = 0; k < kErrorCauses; ++k) {
        tot.pixels[k] += rows[p.name][m.name].causes.pixels[k];
        tot.bad[k] += rows[p.name][m.name].causes.bad[k];
        totf.bad[k] += rows[p.name][m.name].causes_filled.bad[k];
      }
    std::printf("%-14s", m.name.c_str());
    for (int k = 0; k < kErrorCauses; ++k)
      std::printf(" | %s %lld/%lld (%.1f ; %.1f %%)", to_string(ErrorCause(k)).c_str(), tot.bad[k], tot.pixels[k],
                  100.0 * double(tot.bad[k]) / double(std::max(1LL, tot.pixels[k])),
                  100.0 * double(totf.bad[k]) / double(std::max(1LL, tot.pixels[k])));
    std::printf("\n");
  }
  if (!json_path.empty()) {
    std::string command;
    for (int i = 0; i < argc; ++i) command += std::string(i ? " " : "") + argv[i];
    const std::time_t now = std::time(nullptr);
    char date[64];
    std::strftime(date, sizeof date, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
    const json out{{"meta", {{"tool", "bench_realdata"}, {"command", command}, {"date", date}, {"machine", machine()},
                             {"threads", threads}, {"repeat", repeat}}},
                   {"pairs", jpairs},
                   {"means", jmeans}};
    std::ofstream(json_path) << out.dump(2) << "\n";
  }
  return 0;
}

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {  // an unreadable pair: one line, nothing measured
    std::fprintf(stderr, "bench_realdata: error: %s\n", e.what());
    return 3;
  }
}
