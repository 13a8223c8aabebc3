// Calibration targets: chessboard, ChArUco and circle-grid boards, their board-frame geometry and
// the ArUco dictionary names (shared by calibration and the simulator that renders the boards).
#pragma once
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/io.hpp"

namespace binocle::calib {

enum class Pattern { chessboard, charuco, circles };
std::string to_string(Pattern p);
Pattern pattern_from_string(const std::string& s);  // throws bad_input
// cv::aruco::PREDEFINED_DICTIONARY_NAME of a name such as DICT_4X4_50; -1 when unknown.
int aruco_dictionary_id(const std::string& name);

// The calibration target.
struct Board {
  Pattern pattern = Pattern::chessboard;
  int cols = 9;   // chessboard: inner corners per row; circles: circles per row; charuco: squares per row
  int rows = 6;   // same, per column
  double square = 1.0;  // square side (chessboard, charuco) or circle spacing (asymmetric: row pitch), rig's unit (mm)
  double marker = 0.0;  // charuco: marker side, same unit (0 = 0.7 * square)
  std::string dict = "DICT_4X4_50";  // charuco: ArUco dictionary name
  // circles: asymmetric grid (OpenCV's acircles pattern; cols circles per row, circle (row i, col j)
  // at ((2j + i % 2) square, i square)), else a symmetric grid at (j square, i square).
  bool asymmetric = true;

  // Board-frame points (z = 0) of every detectable feature, indexed by feature id.
  std::vector<cv::Point3f> object_points() const;
  bool validate(std::string* why) const;
  json to_json() const;
};

}  // namespace binocle::calib
