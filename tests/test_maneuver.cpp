// binocle-avoid decide (issue #8, offline half): seed 002's scenarios and turn formula, the
// freest-heading choice on polar profiles, hysteresis, TTC slow-down, steps, bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "binocle/error.hpp"
#include "binocle/maneuver.hpp"
#include "testing.hpp"

using namespace binocle;
using binocle::testing::run_tool;
using binocle::testing::TempDir;

namespace {

constexpr int kWidth = 640;  // seed 002's 640x480 images

json box_record(const std::string& frame, double x, double w, double distance_mm) {
  return json{{"frame", frame},
              {"image_width", kWidth},
              {"obstacles", json::array({json{{"id", "o1"},
                                              {"kind", "positive"},
                                              {"bbox", {x, 180, w, 120}},
                                              {"distance_mm", distance_mm},
                                              {"bearing_deg", 0},
                                              {"confidence", 0.9}}})}};
}

ManeuverDecision decide_one(const json& rec, ManeuverOptions o = {}) {
  ManeuverPlanner p(o);
  return p.decide(parse_obstacle_frame(rec, "test"));
}

// A wall-like profile: range r(b) over bearings -40..40, with a given range inside [lo, hi] deg.
json profile(double far_range, double lo, double hi, double near_range) {
  json b = json::array(), r = json::array();
  for (double a = -40; a <= 40; a += 1) {
    b.push_back(a);
    r.push_back(a >= lo && a <= hi ? near_range : far_range);
  }
  return json{{"bearing_deg", b}, {"range_mm", r}};
}

}  // namespace

// --- Seed 002's three scenarios ---------------------------------------------------------------

TEST(Maneuver, Seed002ObstacleSlightlyRightTurnsLeft) {
  // Box from x = 352 to 472 px: left edge x_l = 352 − 320 = 32 px from the middle.
  const auto d = decide_one(box_record("r", 352, 120, 800));
  EXPECT_EQ(d.action, "left");
  EXPECT_DOUBLE_EQ(d.turn_percent, 32.0 / 320.0 * 100.0);  // a_l = x_l / (I_w/2) · 100 %
  EXPECT_GT(d.speed, 0);
  ASSERT_TRUE(d.nearest_distance_mm);
  EXPECT_DOUBLE_EQ(*d.nearest_distance_mm, 800);
}

TEST(Maneuver, Seed002ObstacleSlightlyLeftTurnsRight) {
  // Box from x = 150 to 272 px: x_r = 320 − 272 = 48 px.
  const auto d = decide_one(box_record("l", 150, 122, 900));
  EXPECT_EQ(d.action, "right");
  EXPECT_DOUBLE_EQ(d.turn_percent, 48.0 / 320.0 * 100.0);  // a_r = x_r / (I_w/2) · 100 %
}

TEST(Maneuver, Seed002CloserThanNearStops) {
  ManeuverOptions o;
  o.near_mm = 400;
  const auto d = decide_one(box_record("s", 352, 120, 399), o);
  EXPECT_EQ(d.action, "stop");
  EXPECT_EQ(d.speed, 0);
  EXPECT_NE(d.reason.find("near"), std::string::npos);
  // Exactly at n it is a medium obstacle (turn), beyond f it is forward.
  EXPECT_EQ(decide_one(box_record("s", 352, 120, 400), o).action, "left");
  const auto far = decide_one(box_record("f", 352, 120, o.far_mm), o);
  EXPECT_EQ(far.action, "forward");
  EXPECT_EQ(far.speed, o.forward_speed);
}

TEST(Maneuver, SeedTurnPercentFormulaAndOvershootConstant) {
  // a_l for edges 0..320 px right of the middle; overshoot -> constant.
  for (double xl : {1.0, 64.0, 160.0, 319.0})
    EXPECT_DOUBLE_EQ(seed_turn_percent({320 + xl, 0, 10, 10}, kWidth, true, 10), xl / 320 * 100);
  for (double xr : {1.0, 100.0, 300.0})
    EXPECT_DOUBLE_EQ(seed_turn_percent({320 - xr - 50, 0, 50, 10}, kWidth, false, 10), xr / 320 * 100);
  EXPECT_DOUBLE_EQ(seed_turn_percent({300, 0, 100, 10}, kWidth, true, 10), 10);   // left edge left of middle
  EXPECT_DOUBLE_EQ(seed_turn_percent({250, 0, 100, 10}, kWidth, false, 12), 12);  // right edge right of middle
  // An obstacle straddling the middle, mostly right: turn left by the constant.
  const auto d = decide_one(box_record("x", 300, 120, 700));
  EXPECT_EQ(d.action, "left");
  EXPECT_DOUBLE_EQ(d.turn_percent, 10);
}

TEST(Maneuver, MultiWindowPicksTheFreerSide) {
  // The nearest obstacle is slightly right, but the left half is filled by a second one just a
  // little farther: the right side is freer, so the robot turns right (overshoot constant).
  json rec = box_record("m", 330, 60, 700);
  rec["obstacles"].push_back(json{{"id", "o2"}, {"bbox", {0, 100, 300, 200}}, {"distance_mm", 750}});
  const auto d = decide_one(rec);
  EXPECT_EQ(d.action, "right");
  EXPECT_DOUBLE_EQ(d.turn_percent, 10);
}

// --- Beyond the seed --------------------------------------------------------------------------

TEST(Maneuver, FreestHeadingIsWideEnoughForTheRobot) {
  ManeuverOptions o;
  o.robot_width_mm = 400;
  o.clearance_mm = 50;  // corridor half-width 250 mm
  // Obstacle at 800 mm covering bearings -8..8: straight ahead is blocked.
  const json p = profile(5000, -8, 8, 800);
  const ObstacleFrame fr = parse_obstacle_frame(json{{"profile", p}}, "t");
  const auto h = freest_heading(*fr.profile, o, 0, 1200);
  ASSERT_TRUE(h);
  // Analytic: the obstacle's edge point at 8 deg, 800 mm must be >= 250 mm off the heading ray:
  // 800·sin(θ − 8°) >= 250  ->  θ >= 8 + asin(250/800) = 26.2 deg; the 1-deg search gives 27.
  EXPECT_DOUBLE_EQ(std::abs(*h), 27.0);
  // A narrower robot passes closer to the obstacle.
  o.robot_width_mm = 200;
  const auto h2 = freest_heading(*fr.profile, o, 0, 1200);
  ASSERT_TRUE(h2);
  EXPECT_DOUBLE_EQ(std::abs(*h2), std::ceil(8 + std::asin(150.0 / 800) / M_PI * 180));
  // A gap too narrow for the robot is not taken: walls at 600 mm except a 6-deg gap (63 mm wide).
  json b = json::array(), r = json::array();
  for (double a = -30; a <= 30; a += 1) {
    b.push_back(a);
    r.push_back(std::abs(a) <= 3 ? 5000 : 600);
  }
  const auto fr2 = parse_obstacle_frame(json{{"profile", {{"bearing_deg", b}, {"range_mm", r}}}}, "t");
  EXPECT_FALSE(freest_heading(*fr2.profile, o, 0, 1200).has_value());
  const auto d = ManeuverPlanner(o).decide(
      parse_obstacle_frame(json{{"profile", {{"bearing_deg", b}, {"range_mm", r}}},
                                {"obstacles", json::array({json{{"distance_mm", 600}, {"bearing_deg", 5}}})}},
                           "t"));
  EXPECT_EQ(d.action, "stop");
}

TEST(Maneuver, ProfileModeTurnsTowardsTheFreeSideAndFollowsTheCorridorHeading) {
  ManeuverOptions o;  // width 350 + 2·50
  // Obstacle covering -20..5 deg at 900 mm: the free side is the right.
  json rec = json{{"frame", "p"}, {"profile", profile(5000, -20, 5, 900)},
                  {"obstacles", json::array({json{{"id", "a"}, {"distance_mm", 900}, {"bearing_deg", -7}}})}};
  const auto d = decide_one(rec, o);
  EXPECT_EQ(d.action, "right");
  ASSERT_TRUE(d.heading_deg);
  EXPECT_GT(*d.heading_deg, 5.0);
  EXPECT_NEAR(d.turn_percent, *d.heading_deg / o.half_fov_deg * 100, 1e-9);
  // An obstacle inside f but well off the path: forward.
  json side = json{{"profile", profile(5000, 25, 35, 900)},
                   {"obstacles", json::array({json{{"distance_mm", 900}, {"bearing_deg", 30}}})}};
  EXPECT_EQ(decide_one(side, o).action, "forward");
  // The corridor heading is the goal when confident: the free heading nearest 12 deg.
  side["heading"] = {{"heading_deg", -12}, {"confidence", 0.9}};
  const auto c = decide_one(side, o);
  EXPECT_EQ(c.action, "left");
  EXPECT_DOUBLE_EQ(*c.heading_deg, -12);
}

TEST(Maneuver, HysteresisPreventsFlipFlopOnNoisyInput) {
  // An obstacle straddling the middle whose centre jitters ±4 px around it, frame after frame.
  ManeuverPlanner with(ManeuverOptions{});
  ManeuverOptions none;
  none.hysteresis = 0;
  ManeuverPlanner without(none);
  int flips_with = 0, flips_without = 0;
  std::string last_with, last_without;
  for (int i = 0; i < 20; ++i) {
    const double x = 260 + (i % 2 ? 4 : -4);  // centre at 316 or 324 px
    const auto fr = parse_obstacle_frame(box_record(std::to_string(i), x, 120, 800), "t");
    const auto a = with.decide(fr), b = without.decide(fr);
    if (!last_with.empty() && a.action != last_with) ++flips_with;
    if (!last_without.empty() && b.action != last_without) ++flips_without;
    last_with = a.action;
    last_without = b.action;
    EXPECT_NE(a.action, "forward");
  }
  EXPECT_EQ(flips_with, 0);
  EXPECT_EQ(flips_without, 19);  // the plain rule follows the noise
  // Clear evidence still switches: the obstacle moves well to the left half.
  const auto clear = with.decide(parse_obstacle_frame(box_record("z", 40, 200, 800), "t"));
  EXPECT_EQ(clear.action, "right");
}

TEST(Maneuver, ProfileHysteresisKeepsTheSideOfNearlyEqualGaps) {
  // Obstacle dead ahead, symmetric: both sides equally free. The first frame picks one; a profile
  // slightly favouring the other side (by 2 deg) does not flip it.
  ManeuverPlanner p(ManeuverOptions{});
  auto rec = [](double lo, double hi) {
    return parse_obstacle_frame(json{{"profile", profile(5000, lo, hi, 800)},
                                     {"obstacles", json::array({json{{"distance_mm", 800}, {"bearing_deg", 0}}})}},
                                "t");
  };
  const auto first = p.decide(rec(-6, 6));
  ASSERT_TRUE(first.action == "left" || first.action == "right");
  const bool left = first.action == "left";
  const auto second = p.decide(left ? rec(-4, 8) : rec(-8, 4));  // the other side is now 2 deg nearer
  EXPECT_EQ(second.action, first.action);
}

TEST(Maneuver, TimeToCollisionSlowsAndStops) {
  ManeuverOptions o;  // stop < 1 s, slow < 4 s
  json rec = json{{"frame", "t"}, {"targets", json::array({json{{"id", "walker"}, {"ttc_s", 2.5}}})}};
  const auto slow = decide_one(rec, o);
  EXPECT_EQ(slow.action, "forward");
  EXPECT_DOUBLE_EQ(slow.speed, o.forward_speed * (2.5 - 1.0) / (4.0 - 1.0));
  ASSERT_TRUE(slow.ttc_s);
  EXPECT_DOUBLE_EQ(*slow.ttc_s, 2.5);
  rec["targets"][0]["ttc_s"] = 10.0;
  EXPECT_DOUBLE_EQ(decide_one(rec, o).speed, o.forward_speed);
  rec["targets"][0]["ttc_s"] = 0.8;
  const auto stop = decide_one(rec, o);
  EXPECT_EQ(stop.action, "stop");
  EXPECT_NE(stop.reason.find("walker"), std::string::npos);
  rec["targets"][0]["ttc_s"] = -1.0;  // receding: ignored
  EXPECT_DOUBLE_EQ(decide_one(rec, o).speed, o.forward_speed);
}

TEST(Maneuver, StepTraversability) {
  ManeuverOptions o;  // max step 30 mm, near 400, far 1200
  auto with_step = [](double h, double dist, std::optional<bool> trav = {}) {
    json s{{"height_mm", h}, {"distance_mm", dist}};
    if (trav) s["traversable"] = *trav;
    return json{{"frame", "s"}, {"image_width", kWidth}, {"step", s}};
  };
  EXPECT_EQ(decide_one(with_step(20, 300), o).action, "forward");   // a low sill: drive over
  EXPECT_EQ(decide_one(with_step(-25, 300), o).action, "forward");  // a small drop
  EXPECT_EQ(decide_one(with_step(45, 300), o).action, "stop");      // a kerb, close
  EXPECT_EQ(decide_one(with_step(-80, 350), o).action, "stop");     // a stair down
  EXPECT_EQ(decide_one(with_step(10, 300, false), o).action, "stop");  // the measurer says no
  const auto turn = decide_one(with_step(45, 800), o);              // ahead: turn before it
  EXPECT_TRUE(turn.action == "left" || turn.action == "right");
  EXPECT_DOUBLE_EQ(turn.turn_percent, o.overshoot_percent);
  EXPECT_EQ(decide_one(with_step(45, 2000), o).action, "forward");  // beyond far
}

TEST(Maneuver, ParseErrorsNameTheField) {
  auto expect_bad = [](const json& rec, const std::string& what) {
    try {
      parse_obstacle_frame(rec, "in.jsonl: line 7");
      FAIL() << rec.dump();
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ExitCode::bad_input);
      EXPECT_NE(std::string(e.what()).find("in.jsonl: line 7: " + what), std::string::npos) << e.what();
    }
  };
  expect_bad(json{{"obstacles", json::array({json{{"id", "a"}}})}}, "obstacles[0].distance_mm");
  expect_bad(json{{"obstacles", json::array({json{{"distance_mm", "far"}}})}}, "obstacles[0].distance_mm");
  expect_bad(json{{"obstacles", json::array({json{{"distance_mm", 5}, {"bbox", {1, 2, 3}}}})}}, "obstacles[0].bbox");
  expect_bad(json{{"profile", {{"bearing_deg", {1, 2}}, {"range_mm", {1}}}}}, "profile.range_mm");
  expect_bad(json{{"step", {{"height_mm", 3}}}}, "step.distance_mm");
  expect_bad(json::array(), "expected a JSON object");
  // centroid_mm alone gives distance and bearing.
  const auto fr = parse_obstacle_frame(
      json{{"obstacles", json::array({json{{"centroid_mm", {500, 0, 500}}}})}}, "t");
  EXPECT_DOUBLE_EQ(fr.obstacles[0].distance_mm, 500);
  EXPECT_NEAR(fr.obstacles[0].bearing_deg, 45, 1e-12);
}

TEST(Maneuver, OptionsValidateNameTheField) {
  std::string why;
  ManeuverOptions o;
  o.far_mm = 300;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("far_mm"), std::string::npos);
  o = {};
  o.windows = 3;
  EXPECT_FALSE(o.validate(&why));
  EXPECT_NE(why.find("windows"), std::string::npos);
  EXPECT_THROW(ManeuverPlanner{o}, Error);
}

// --- The CLI ----------------------------------------------------------------------------------

TEST(AvoidCli, DecideWritesOneRecordPerFrame) {
  TempDir tmp;
  std::string in = box_record("000001", 384, 120, 800).dump() + "\n" + box_record("000002", 150, 122, 900).dump() +
                   "\n\n" + box_record("000003", 352, 120, 300).dump() + "\n";
  const auto r = run_tool("binocle-avoid", {"decide", "-", "-o", (tmp / "d.jsonl").string(), "-q"}, in);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  std::ifstream f(tmp / "d.jsonl");
  std::vector<json> recs;
  for (std::string line; std::getline(f, line);) recs.push_back(json::parse(line));
  ASSERT_EQ(recs.size(), 3u);
  const char* actions[] = {"left", "right", "stop"};
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(recs[i]["format"], "binocle.maneuver/1");
    EXPECT_EQ(recs[i]["action"], actions[i]);
    for (const char* k : {"frame", "turn_percent", "speed", "reason", "nearest"}) EXPECT_TRUE(recs[i].contains(k)) << k;
    EXPECT_TRUE(recs[i]["nearest"].contains("distance_mm"));
    EXPECT_TRUE(recs[i]["nearest"].contains("bearing_deg"));
  }
  EXPECT_EQ(recs[0]["frame"], "000001");
  EXPECT_DOUBLE_EQ(recs[0]["turn_percent"].get<double>(), 20.0);  // x_l = 64 px of 320
  EXPECT_EQ(recs[0]["meta"]["tool"], "binocle-avoid");
}

// --dump-config with non-default flags, fed back with --config, decides the same as the flags did
// (byte for byte but for the first record's meta); a flag beside --config wins; an unknown key is
// bad input naming the file and the key.
TEST(AvoidCli, DecideDumpedConfigReplaysToTheSameDecisions) {
  TempDir tmp;
  const std::string in = box_record("000001", 384, 120, 800).dump() + "\n" + box_record("000002", 150, 122, 900).dump() +
                         "\n" + box_record("000003", 352, 120, 300).dump() + "\n";
  const std::vector<std::string> flags = {"decide", "-", "--near", "850", "--far", "2000", "--no-profile",
                                          "--overshoot", "15"};
  auto dump_args = flags;
  dump_args.push_back("--dump-config");
  const auto dump = run_tool("binocle-avoid", dump_args);
  ASSERT_EQ(dump.exit_code, 0) << dump.err;
  EXPECT_EQ(json::parse(dump.out)["use_profile"], false);
  const fs::path cfg = tmp / "decide.json";
  std::ofstream(cfg) << dump.out;
  const auto a = run_tool("binocle-avoid", flags, in);
  const auto b = run_tool("binocle-avoid", {"decide", "-", "--config", cfg.string()}, in);
  const auto plain = run_tool("binocle-avoid", {"decide", "-"}, in);
  ASSERT_EQ(a.exit_code, 0) << a.err;
  ASSERT_EQ(b.exit_code, 0) << b.err;
  const auto strip = [](const std::string& out) {
    std::string s;
    for (json r : binocle::testing::parse_records(out)) {
      r.erase("meta");
      s += r.dump() + "\n";
    }
    return s;
  };
  EXPECT_EQ(strip(a.out), strip(b.out));
  EXPECT_NE(strip(a.out), strip(plain.out));  // the options change the decisions: 800 mm is near now
  EXPECT_EQ(binocle::testing::parse_records(a.out).at(0)["action"], "stop");

  const auto wins = run_tool("binocle-avoid", {"decide", "--config", cfg.string(), "--near", "400", "--dump-config"});
  ASSERT_EQ(wins.exit_code, 0) << wins.err;
  EXPECT_EQ(json::parse(wins.out)["near_mm"], 400.0);
  EXPECT_EQ(json::parse(wins.out)["overshoot_percent"], 15.0);
  std::ofstream(cfg) << R"({"near": 1})";
  const auto bad = run_tool("binocle-avoid", {"decide", "-", "--config", cfg.string()}, in);
  EXPECT_EQ(bad.exit_code, 3);
  EXPECT_NE(bad.err.find(cfg.string() + ": unknown key 'near'"), std::string::npos) << bad.err;
}

TEST(AvoidCli, MalformedLineIsExit3WithItsLineNumberAndNoOutputFile) {
  TempDir tmp;
  const std::string in = box_record("1", 352, 120, 800).dump() + "\n{\"frame\": \n";
  const auto r = run_tool("binocle-avoid", {"decide", "-", "-o", (tmp / "d.jsonl").string()}, in);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("binocle-avoid: error: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("line 2"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp / "d.jsonl"));
  // A well-formed line with a bad field: its line number and the field.
  const auto b = run_tool("binocle-avoid", {"decide", "-"}, "{}\n{\"obstacles\": [{\"bbox\": [1,2,3,4]}]}\n");
  EXPECT_EQ(b.exit_code, 3);
  EXPECT_NE(b.err.find("line 2: obstacles[0].distance_mm"), std::string::npos) << b.err;
}

TEST(AvoidCli, UsageErrors) {
  const auto l = run_tool("binocle-avoid", {"live"});  // live needs --left
  EXPECT_EQ(l.exit_code, 2);
  EXPECT_NE(l.err.find("--left"), std::string::npos) << l.err;
  EXPECT_EQ(run_tool("binocle-avoid", {}).exit_code, 2);
  EXPECT_EQ(run_tool("binocle-avoid", {"decide", "--near", "900", "--far", "500"}).exit_code, 2);
  const auto d = run_tool("binocle-avoid", {"decide", "--dump-config", "--near", "350"});
  ASSERT_EQ(d.exit_code, 0) << d.err;
  EXPECT_DOUBLE_EQ(json::parse(d.out)["near_mm"].get<double>(), 350);
  EXPECT_EQ(run_tool("binocle-avoid", {"decide", "missing.jsonl"}).exit_code, 3);
}
