#include "binocle/board.hpp"

#include <map>

#include <opencv2/aruco/dictionary.hpp>

#include "binocle/error.hpp"

namespace binocle::calib {
namespace {

const std::map<std::string, int>& dictionaries() {
  static const std::map<std::string, int> d = {
      {"DICT_4X4_50", cv::aruco::DICT_4X4_50},     {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
      {"DICT_4X4_250", cv::aruco::DICT_4X4_250},   {"DICT_5X5_50", cv::aruco::DICT_5X5_50},
      {"DICT_5X5_100", cv::aruco::DICT_5X5_100},   {"DICT_5X5_250", cv::aruco::DICT_5X5_250},
      {"DICT_6X6_50", cv::aruco::DICT_6X6_50},     {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
      {"DICT_6X6_250", cv::aruco::DICT_6X6_250},   {"DICT_7X7_50", cv::aruco::DICT_7X7_50},
      {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL}};
  return d;
}

}  // namespace

std::string to_string(Pattern p) {
  switch (p) {
    case Pattern::chessboard: return "chessboard";
    case Pattern::charuco: return "charuco";
    case Pattern::circles: return "circles";
  }
  return "chessboard";
}

int aruco_dictionary_id(const std::string& name) {
  const auto it = dictionaries().find(name);
  return it == dictionaries().end() ? -1 : it->second;
}

Pattern pattern_from_string(const std::string& s) {
  if (s == "chessboard") return Pattern::chessboard;
  if (s == "charuco") return Pattern::charuco;
  if (s == "circles") return Pattern::circles;
  throw_bad_input("", "unknown pattern '" + s + "' (chessboard, charuco, circles)");
}

std::vector<cv::Point3f> Board::object_points() const {
  std::vector<cv::Point3f> p;
  const int c = pattern == Pattern::charuco ? cols - 1 : cols;
  const int r = pattern == Pattern::charuco ? rows - 1 : rows;
  // ChArUco corner k sits at ((k % (cols-1)) + 1, (k / (cols-1)) + 1) squares, as in OpenCV.
  const double off = pattern == Pattern::charuco ? square : 0.0;
  const bool acircles = pattern == Pattern::circles && asymmetric;
  for (int y = 0; y < r; ++y)
    for (int x = 0; x < c; ++x)
      p.emplace_back(float(off + (acircles ? 2 * x + y % 2 : x) * square), float(off + y * square), 0.f);
  return p;
}

bool Board::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  const int minimum = pattern == Pattern::charuco ? 3 : 2;
  if (cols < minimum || rows < minimum)
    return fail("cols/rows must be at least " + std::to_string(minimum) + " (" +
                (pattern == Pattern::charuco ? "squares" : "inner corners") + ")");
  if (!(square > 0)) return fail("square must be positive");
  if (pattern == Pattern::charuco) {
    if (marker < 0 || marker >= square) return fail("marker must be positive and smaller than square");
    if (!dictionaries().count(dict)) return fail("dict '" + dict + "' is not a known ArUco dictionary");
  }
  return true;
}

json Board::to_json() const {
  json j = {{"pattern", to_string(pattern)}, {"cols", cols}, {"rows", rows}, {"square", square}};
  if (pattern == Pattern::charuco) {
    j["marker"] = marker > 0 ? marker : 0.7 * square;
    j["dict"] = dict;
  }
  if (pattern == Pattern::circles) j["asymmetric"] = asymmetric;
  return j;
}

}  // namespace binocle::calib
