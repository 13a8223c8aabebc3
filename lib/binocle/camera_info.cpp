#include "binocle/camera_info.hpp"

#include <cmath>
#include <sstream>
#include <string_view>

#include "binocle/run_context.hpp"
#include "binocle/error.hpp"
#include "binocle/yaml_file.hpp"

namespace binocle {

std::string ros_camera_info(const Rig& rig, bool right, const std::string& camera_name) {
  const Camera& cam = right ? *rig.right : rig.left;
  auto row = [](const cv::Mat& m, double scale_last_col = 1.0) {
    std::ostringstream s;
    s.precision(12);
    s << "[";
    for (int i = 0; i < m.rows; ++i)
      for (int j = 0; j < m.cols; ++j) {
        double v = m.at<double>(i, j);
        if (j == 3) v *= scale_last_col;
        s << (i || j ? ", " : "") << v;
      }
    s << "]";
    return s.str();
  };
  const std::string model = rig.model == DistortionModel::plumb_bob ? "plumb_bob"
                            : rig.model == DistortionModel::rational ? "rational_polynomial"
                                                                     : "equidistant";
  cv::Mat Rm = rig.is_stereo() && rig.has_rectification() ? (right ? rig.R2 : rig.R1) : cv::Mat::eye(3, 3, CV_64F);
  cv::Mat P;
  if (rig.is_stereo() && rig.has_rectification()) {
    P = right ? rig.P2 : rig.P1;
  } else {
    P = cv::Mat::zeros(3, 4, CV_64F);
    cv::Mat(cam.K).copyTo(P(cv::Rect(0, 0, 3, 3)));
  }
  std::ostringstream y;
  y << "# " << provenance().to_line() << "\n";
  y << "image_width: " << rig.image_size.width << "\nimage_height: " << rig.image_size.height << "\n";
  y << "camera_name: " << camera_name << "\n";
  y << "camera_matrix:\n  rows: 3\n  cols: 3\n  data: " << row(cv::Mat(cam.K)) << "\n";
  y << "distortion_model: " << model << "\n";
  y << "distortion_coefficients:\n  rows: 1\n  cols: " << cam.D.total() << "\n  data: " << row(cam.D) << "\n";
  y << "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: " << row(Rm) << "\n";
  y << "projection_matrix:\n  rows: 3\n  cols: 4\n  data: " << row(P, 1e-3) << "\n";
  return y.str();
}

namespace {
// `key.data` of a camera_info matrix: rows x cols numbers (cols 0: any count, for D).
cv::Mat ros_matrix(const cv::FileStorage& fs, const std::string& key, int rows, int cols, const std::string& file) {
  const cv::FileNode n = fs[key];
  if (n.empty() || !n.isMap()) throw_bad_input(file, "missing key '" + key + "'");
  const cv::FileNode d = n["data"];
  if (d.empty() || !d.isSeq()) throw_bad_input(file, "'" + key + "' has no data list");
  const int count = int(d.size());
  if (cols > 0 && count != rows * cols)
    throw_bad_input(file, "'" + key + "' has " + std::to_string(count) + " numbers, expected " +
                              std::to_string(rows * cols));
  cv::Mat m(rows, cols > 0 ? cols : count, CV_64F);
  for (int i = 0; i < count; ++i) {
    if (!d[i].isReal() && !d[i].isInt()) throw_bad_input(file, "'" + key + "' data[" + std::to_string(i) + "] is not a number");
    m.at<double>(i) = double(d[i]);
    if (!std::isfinite(m.at<double>(i))) throw_bad_input(file, "'" + key + "' data[" + std::to_string(i) + "] is not finite");
  }
  return m;
}

bool is_rotation(const cv::Matx33d& R) {
  return cv::norm(R.t() * R - cv::Matx33d::eye(), cv::NORM_INF) < 1e-6 && cv::determinant(R) > 0;
}

RosCameraInfo ros_camera_info_fields(const cv::FileStorage& fs, const std::string& file) {
  RosCameraInfo c;
  c.path = file;
  for (const char* k : {"image_width", "image_height"})
    if (!fs[k].isInt() || int(fs[k]) <= 0) throw_bad_input(file, std::string("missing or bad key '") + k + "'");
  c.image_size = {int(fs["image_width"]), int(fs["image_height"])};
  if (fs["camera_name"].isString()) c.camera_name = std::string(fs["camera_name"]);
  c.distortion_model = fs["distortion_model"].isString() ? std::string(fs["distortion_model"]) : "";
  c.K = cv::Matx33d(ros_matrix(fs, "camera_matrix", 3, 3, file));
  c.D = ros_matrix(fs, "distortion_coefficients", 1, 0, file);
  c.R = cv::Matx33d(ros_matrix(fs, "rectification_matrix", 3, 3, file));
  c.P = cv::Matx34d(ros_matrix(fs, "projection_matrix", 3, 4, file));
  check_ros_camera_info(c);
  return c;
}
}  // namespace

void check_ros_camera_info(RosCameraInfo& c) {
  const std::string& file = c.path;
  check_image_size(c.image_size.width, c.image_size.height, file, "camera_info");
  if (c.distortion_model != "plumb_bob" && c.distortion_model != "rational_polynomial" &&
      c.distortion_model != "equidistant")
    throw_bad_input(file, "distortion_model '" + c.distortion_model +
                              "' is not one of plumb_bob, rational_polynomial, equidistant");
  const size_t n = c.D.total();
  const bool ok = c.distortion_model == "plumb_bob"             ? (n == 4 || n == 5)
                  : c.distortion_model == "rational_polynomial" ? (n == 8 || n == 12 || n == 14)
                                                                : n == 4;
  if (!ok) throw_bad_input(file, "distortion_coefficients: " + std::to_string(n) + " for " + c.distortion_model);
  if (c.distortion_model == "plumb_bob" && n == 4) cv::hconcat(c.D, cv::Mat::zeros(1, 1, CV_64F), c.D);  // k3 = 0
  for (const double v : c.K.val) if (!std::isfinite(v)) throw_bad_input(file, "camera_matrix: not finite");
  for (const double v : c.R.val) if (!std::isfinite(v)) throw_bad_input(file, "rectification_matrix: not finite");
  for (const double v : c.P.val) if (!std::isfinite(v)) throw_bad_input(file, "projection_matrix: not finite");
  if (!cv::checkRange(c.D)) throw_bad_input(file, "distortion_coefficients: not finite");
  if (!(c.K(0, 0) > 0 && c.K(1, 1) > 0)) throw_bad_input(file, "camera_matrix: focal lengths must be > 0");
  if (!(c.P(0, 0) > 0 && c.P(1, 1) > 0)) throw_bad_input(file, "projection_matrix: focal lengths must be > 0");
  if (!is_rotation(c.R)) throw_bad_input(file, "rectification_matrix is not a rotation");
}

RosCameraInfo load_ros_camera_info(const fs::path& path) {
  return parse_ros_camera_info(read_text_file(path), path.string());
}

RosCameraInfo parse_ros_camera_info(const std::string& file_text, const std::string& file) {
  std::string text = file_text;
  // camera_info is a mapping whose lists are flow lists ([a, b, ...]; ROS writes them so). Block
  // sequences are refused before OpenCV's YAML parser sees them: some malformed ones keep it busy
  // for minutes (found by fuzz_camera_info).
  for (size_t at = 0, line = 1; at < text.size(); ++line) {
    const size_t nl = std::min(text.find('\n', at), text.size());
    const size_t first = text.find_first_not_of(" \t", at);
    const std::string_view rest(text.data() + std::min(first, nl), nl - std::min(first, nl));
    const bool document_start = rest == "---" || rest.rfind("--- ", 0) == 0;
    if (first < nl && text[first] == '-' && !document_start)
      throw_bad_input(file, "line " + std::to_string(line) +
                                ": a block sequence ('- '): camera_info lists are flow lists [a, b, ...]");
    at = nl + 1;
  }
  // ROS writes plain YAML; OpenCV's reader wants its directive first.
  if (text.rfind("%YAML", 0) == 0) text = text.substr(std::min(text.size(), text.find('\n')));
  text = "%YAML:1.0\n" + text;
  const cv::FileStorage fs = open_yaml_text(text, file, "camera_info YAML");
  try {
    return ros_camera_info_fields(fs, file);
  } catch (const Error&) {
    throw;
  } catch (const cv::Exception& e) {
    throw_bad_input(file, "malformed camera_info YAML (" + std::string(e.err) + ")");
  } catch (const std::exception& e) {
    throw_bad_input(file, std::string("malformed camera_info YAML (") + e.what() + ")");
  }
}

Rig rig_from_ros_camera_info(const RosCameraInfo& l, const RosCameraInfo& r) {
  const std::string both = l.path + ", " + r.path;
  if (l.image_size != r.image_size) throw_bad_input(both, "the two cameras' image sizes differ");
  if (l.distortion_model != r.distortion_model) throw_bad_input(both, "the two cameras' distortion models differ");
  // The rectified cameras share K' (fx', fy', and cy' for a horizontal pair, cx' for a vertical one).
  auto near = [](double a, double b) { return std::abs(a - b) <= 1e-6 * std::max(1.0, std::abs(a)); };
  const cv::Matx33d Kp(l.P(0, 0), l.P(0, 1), l.P(0, 2), l.P(1, 0), l.P(1, 1), l.P(1, 2), l.P(2, 0), l.P(2, 1), l.P(2, 2));
  auto last_col = [](const cv::Matx34d& P) { return cv::Vec3d(P(0, 3), P(1, 3), P(2, 3)) * 1000.0; };  // m -> mm
  const cv::Vec3d t1 = Kp.inv() * last_col(l.P), t2 = Kp.inv() * last_col(r.P);
  const cv::Vec3d t = t2 - t1;
  if (cv::norm(t) == 0) {
    const bool unrectified = cv::norm(l.R - cv::Matx33d::eye(), cv::NORM_INF) == 0 &&
                             cv::norm(r.R - cv::Matx33d::eye(), cv::NORM_INF) == 0;
    throw_bad_input(both, std::string("the stereo extrinsics are missing: both projection matrices have Tx = Ty = 0") +
                              (unrectified ? " and identity rectification (an unrectified pair: calibrate it as a stereo pair)"
                                           : " (no baseline)"));
  }
  const bool vertical = std::abs(t[1]) > std::abs(t[0]);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (!near(l.P(i, j), r.P(i, j)) && !(i == 0 && j == 2 && !vertical) && !(i == 1 && j == 2 && vertical))
        throw_bad_input(both, cv::format("projection_matrix[%d][%d] differs (%.9g vs %.9g): not one rectified pair",
                                         i, j, l.P(i, j), r.P(i, j)));
  Rig rig;
  rig.image_size = l.image_size;
  rig.model = distortion_model_from_string(l.distortion_model);
  rig.left = Camera{l.K, l.D.clone()};
  rig.right = Camera{r.K, r.D.clone()};
  rig.R = r.R.t() * l.R;
  rig.T = r.R.t() * t;
  rig.update_essential();
  auto mm = [](const cv::Matx34d& P) {
    cv::Mat m = cv::Mat(P).clone();
    m.col(3) *= 1000.0;
    return m;
  };
  rig.R1 = cv::Mat(l.R).clone();
  rig.R2 = cv::Mat(r.R).clone();
  rig.P1 = mm(l.P);
  rig.P2 = mm(r.P);
  // As cv::stereoRectify: the baseline component along the pair's axis, in the rectified frame.
  const double tb = vertical ? t[1] : t[0];
  const double c1 = vertical ? l.P(1, 2) : l.P(0, 2), c2 = vertical ? r.P(1, 2) : r.P(0, 2);
  cv::Mat Q = cv::Mat::eye(4, 4, CV_64F);
  Q.at<double>(0, 3) = -l.P(0, 2);
  Q.at<double>(1, 3) = -l.P(1, 2);
  Q.at<double>(2, 2) = 0;
  Q.at<double>(2, 3) = vertical ? l.P(1, 1) : l.P(0, 0);
  Q.at<double>(3, 2) = -1.0 / tb;
  Q.at<double>(3, 3) = (c1 - c2) / tb;
  rig.Q = Q;
  std::string why;
  if (!rig.validate(&why)) throw_bad_input(both, why);
  return rig;
}

}  // namespace binocle
