#include "binocle/rig.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "binocle/error.hpp"
#include "binocle/io.hpp"
#include "binocle/yaml_file.hpp"

namespace binocle {

std::string to_string(DistortionModel m) {
  switch (m) {
    case DistortionModel::plumb_bob: return "plumb_bob";
    case DistortionModel::rational: return "rational";
    case DistortionModel::fisheye: return "fisheye";
  }
  return "plumb_bob";
}

DistortionModel distortion_model_from_string(const std::string& s) {
  if (s == "plumb_bob" || s == "pinhole" || s.empty()) return DistortionModel::plumb_bob;
  if (s == "rational" || s == "rational_polynomial") return DistortionModel::rational;
  if (s == "fisheye" || s == "equidistant") return DistortionModel::fisheye;
  throw_bad_input("", "unknown distortion model '" + s + "' (plumb_bob, rational, fisheye)");
}

double Rig::rectified_focal_px() const {
  if (!has_rectification()) throw_bad_input("", "rig has no rectification (P1, P2, Q)");
  return P1.at<double>(0, 0);
}

double Rig::depth_from_disparity(double d) const {
  if (!has_rectification()) throw_bad_input("", "rig has no rectification (P1, P2, Q)");
  // Q maps (x, y, d, 1) to (X, Y, Z, W); Z/W = f / (Q32 d + Q33).
  const double f = Q.at<double>(2, 3), a = Q.at<double>(3, 2), b = Q.at<double>(3, 3);
  const double w = a * d + b;
  return w > 0 ? f / w : std::numeric_limits<double>::infinity();
}

double Rig::disparity_from_depth(double z) const {
  if (!has_rectification()) throw_bad_input("", "rig has no rectification (P1, P2, Q)");
  const double f = Q.at<double>(2, 3), a = Q.at<double>(3, 2), b = Q.at<double>(3, 3);
  return (f / z - b) / a;
}

void Rig::update_essential() {
  if (!is_stereo()) return;
  const cv::Matx33d tx(0, -T[2], T[1], T[2], 0, -T[0], -T[1], T[0], 0);
  E = tx * R;
  F = right->K.inv().t() * E * left.K.inv();
  if (std::abs(F(2, 2)) > 1e-12) F = F * (1.0 / F(2, 2));
}

void Rig::compute_rectification(double alpha) {
  if (!is_stereo()) throw_bad_input("", "rectification needs a stereo rig");
  cv::Mat r1, r2, p1, p2, q;
  if (model == DistortionModel::fisheye) {
    cv::fisheye::stereoRectify(cv::Mat(left.K), left.D, cv::Mat(right->K), right->D, image_size, cv::Mat(R),
                               cv::Mat(T), r1, r2, p1, p2, q, cv::CALIB_ZERO_DISPARITY, image_size,
                               std::max(0.0, alpha), 1.0);
  } else {
    cv::stereoRectify(cv::Mat(left.K), left.D, cv::Mat(right->K), right->D, image_size, cv::Mat(R), cv::Mat(T),
                      r1, r2, p1, p2, q, cv::CALIB_ZERO_DISPARITY, alpha, image_size);
  }
  r1.convertTo(R1, CV_64F);
  r2.convertTo(R2, CV_64F);
  p1.convertTo(P1, CV_64F);
  p2.convertTo(P2, CV_64F);
  q.convertTo(Q, CV_64F);
}

bool Rig::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (image_size.width <= 0 || image_size.height <= 0) return fail("image_width/image_height must be positive");
  auto check_cam = [&](const Camera& c, const std::string& k, const std::string& d) -> std::string {
    if (!(c.fx() > 0 && c.fy() > 0)) return k + " must have positive focal lengths";
    const int n = int(c.D.total());
    if (model == DistortionModel::fisheye ? n != 4 : (n != 4 && n != 5 && n != 8 && n != 12 && n != 14))
      return d + " has " + std::to_string(n) + " coefficients, wrong for model " + to_string(model);
    return {};
  };
  if (auto w = check_cam(left, "K1", "D1"); !w.empty()) return fail(w);
  if (right) {
    if (auto w = check_cam(*right, "K2", "D2"); !w.empty()) return fail(w);
    if (cv::norm(T) <= 0) return fail("T must be non-zero for a stereo rig");
  }
  if (!laser_planes.empty() && laser_planes.cols != 4) return fail("laser_planes must be N x 4");
  for (int i = 0; i < laser_planes.rows; ++i)
    if (!(cv::norm(laser_planes.row(i).colRange(0, 3)) > 1e-9))
      return fail("laser_planes row " + std::to_string(i) + " has a zero normal");
  if (!P1.empty() && (P1.rows != 3 || P1.cols != 4)) return fail("P1 must be 3x4");
  if (!P2.empty() && (P2.rows != 3 || P2.cols != 4)) return fail("P2 must be 3x4");
  if (!Q.empty() && (Q.rows != 4 || Q.cols != 4)) return fail("Q must be 4x4");
  return true;
}

namespace {

cv::Mat read_mat(const cv::FileStorage& fs, const std::string& key, const std::string& file, bool required,
                 int rows = -1, int cols = -1) {
  const cv::FileNode node = fs[key];
  if (node.empty() || node.isNone()) {
    if (required) throw_bad_input(file, "missing key '" + key + "'");
    return {};
  }
  // OpenCV allocates what a matrix declares before reading its data: the declared size is checked
  // against the data it holds (rig matrices are a few dozen numbers; laser planes N x 4).
  if (node.isMap()) {
    const cv::FileNode r = node["rows"], c = node["cols"], data = node["data"];
    const double declared = r.isInt() && c.isInt() ? double(int(r)) * double(int(c)) : -1;
    if (declared < 0 || declared > 1e6 || !data.isSeq() || double(data.size()) < declared)
      throw_bad_input(file, "key '" + key + "' is not a matrix (rows x cols must match its data)");
  }
  cv::Mat m;
  try {
    node >> m;
  } catch (const cv::Exception&) {
    throw_bad_input(file, "key '" + key + "' is not a matrix");
  }
  if (m.empty()) throw_bad_input(file, "key '" + key + "' is not a matrix");
  if ((rows > 0 && m.rows != rows) || (cols > 0 && m.cols != cols))
    throw_bad_input(file, "key '" + key + "' is " + std::to_string(m.rows) + "x" + std::to_string(m.cols) +
                              ", expected " + std::to_string(rows) + "x" + std::to_string(cols));
  cv::Mat d;
  m.convertTo(d, CV_64F);
  if (!cv::checkRange(d)) throw_bad_input(file, "key '" + key + "' has a NaN or infinite entry");
  return d;
}

int read_int(const cv::FileStorage& fs, const std::string& key, const std::string& file) {
  const cv::FileNode node = fs[key];
  if (node.empty() || node.isNone()) throw_bad_input(file, "missing key '" + key + "'");
  if (!node.isInt() && !node.isReal()) throw_bad_input(file, "key '" + key + "' must be a number");
  const double v = node.real();
  if (!std::isfinite(v) || v != std::floor(v) || std::abs(v) > 1e9)
    throw_bad_input(file, "key '" + key + "' must be an integer");
  return int(v);
}

double read_real(const cv::FileStorage& fs, const std::string& key, const std::string& file) {
  const cv::FileNode node = fs[key];
  if (!node.isInt() && !node.isReal()) throw_bad_input(file, "key '" + key + "' must be a number");
  const double v = node.real();
  if (!std::isfinite(v)) throw_bad_input(file, "key '" + key + "' is NaN or infinite");
  return v;
}

}  // namespace

namespace {

Rig read_rig(const fs::path& path) {
  const std::string file = path.string();
  const cv::FileStorage fs = open_yaml_file(path, "a rig YAML");
  Rig rig;
  rig.image_size = {read_int(fs, "image_width", file), read_int(fs, "image_height", file)};
  check_image_size(rig.image_size.width, rig.image_size.height, file, "image_width x image_height");
  if (!fs["distortion_model"].empty()) {
    try {
      rig.model = distortion_model_from_string(std::string(fs["distortion_model"]));
    } catch (const Error& e) {
      throw_bad_input(file, e.what());
    }
  }
  rig.left.K = cv::Matx33d(read_mat(fs, "K1", file, true, 3, 3));
  rig.left.D = read_mat(fs, "D1", file, true).reshape(1, 1);
  if (!fs["K2"].empty()) {
    Camera r;
    r.K = cv::Matx33d(read_mat(fs, "K2", file, true, 3, 3));
    r.D = read_mat(fs, "D2", file, true).reshape(1, 1);
    rig.right = r;
    rig.R = cv::Matx33d(read_mat(fs, "R", file, true, 3, 3));
    cv::Mat t = read_mat(fs, "T", file, true).reshape(1, 3);
    if (t.total() != 3) throw_bad_input(file, "key 'T' must have 3 elements");
    rig.T = cv::Vec3d(t.at<double>(0), t.at<double>(1), t.at<double>(2));
    rig.update_essential();
    rig.R1 = read_mat(fs, "R1", file, false, 3, 3);
    rig.R2 = read_mat(fs, "R2", file, false, 3, 3);
    rig.P1 = read_mat(fs, "P1", file, false, 3, 4);
    rig.P2 = read_mat(fs, "P2", file, false, 3, 4);
    rig.Q = read_mat(fs, "Q", file, false, 4, 4);
  }
  rig.laser_planes = read_mat(fs, "laser_planes", file, false, -1, 4);
  if (!fs["mount_height_mm"].empty()) rig.mount_height_mm = read_real(fs, "mount_height_mm", file);
  if (!fs["mount_pitch_deg"].empty()) rig.mount_pitch_deg = read_real(fs, "mount_pitch_deg", file);
  std::string why;
  if (!rig.validate(&why)) throw_bad_input(file, why);
  return rig;
}

}  // namespace

Rig load_rig(const fs::path& path) {
  try {
    return read_rig(path);
  } catch (const cv::Exception& e) {  // a node of the wrong kind deep in the file
    std::string err = e.err;
    std::replace(err.begin(), err.end(), '\n', ' ');
    throw_bad_input(path.string(), "malformed rig: " + err);
  }
}

void save_rig(const fs::path& path, const Rig& rig, const std::string& provenance) {
  std::string why;
  if (!rig.validate(&why)) throw Error(ExitCode::internal, "refusing to save an invalid rig: " + why);
  write_atomically(path, [&](const fs::path& tmp) {
    cv::FileStorage fs(tmp.string(), cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!fs.isOpened()) throw_bad_input(path.string(), "cannot write file");
    fs.writeComment("binocle rig: millimetres, pixels; X_right = R * X_left + T; see docs/formats.md");
    if (!provenance.empty()) fs << "meta" << provenance;
    fs << "image_width" << rig.image_size.width << "image_height" << rig.image_size.height;
    fs << "distortion_model" << to_string(rig.model);
    fs << "K1" << cv::Mat(rig.left.K) << "D1" << rig.left.D;
    if (rig.right) {
      fs << "K2" << cv::Mat(rig.right->K) << "D2" << rig.right->D;
      fs << "R" << cv::Mat(rig.R) << "T" << cv::Mat(rig.T) << "E" << cv::Mat(rig.E) << "F" << cv::Mat(rig.F);
      if (rig.has_rectification())
        fs << "R1" << rig.R1 << "R2" << rig.R2 << "P1" << rig.P1 << "P2" << rig.P2 << "Q" << rig.Q;
    }
    if (!rig.laser_planes.empty()) fs << "laser_planes" << rig.laser_planes;
    if (rig.mount_height_mm) fs << "mount_height_mm" << *rig.mount_height_mm;
    if (rig.mount_pitch_deg) fs << "mount_pitch_deg" << *rig.mount_pitch_deg;
    fs.release();
  });
}

RectifyMaps make_rectify_maps(const Rig& rig) {
  if (!rig.is_stereo()) throw_bad_input("", "rectification needs a stereo rig");
  if (!rig.has_rectification()) throw_bad_input("", "rig has no rectification (R1, R2, P1, P2, Q)");
  RectifyMaps m;
  m.size = rig.image_size;
  if (rig.model == DistortionModel::fisheye) {
    cv::fisheye::initUndistortRectifyMap(cv::Mat(rig.left.K), rig.left.D, rig.R1, rig.P1, m.size, CV_16SC2,
                                         m.map1_left, m.map2_left);
    cv::fisheye::initUndistortRectifyMap(cv::Mat(rig.right->K), rig.right->D, rig.R2, rig.P2, m.size, CV_16SC2,
                                         m.map1_right, m.map2_right);
  } else {
    cv::initUndistortRectifyMap(cv::Mat(rig.left.K), rig.left.D, rig.R1, rig.P1, m.size, CV_16SC2, m.map1_left,
                                m.map2_left);
    cv::initUndistortRectifyMap(cv::Mat(rig.right->K), rig.right->D, rig.R2, rig.P2, m.size, CV_16SC2,
                                m.map1_right, m.map2_right);
  }
  return m;
}

void rectify_pair(const RectifyMaps& maps, const cv::Mat& left, const cv::Mat& right, cv::Mat& left_rect,
                  cv::Mat& right_rect, int interpolation) {
  cv::remap(left, left_rect, maps.map1_left, maps.map2_left, interpolation, cv::BORDER_CONSTANT);
  cv::remap(right, right_rect, maps.map1_right, maps.map2_right, interpolation, cv::BORDER_CONSTANT);
}

std::vector<cv::Point2d> undistort_to_normalized(const Camera& cam, DistortionModel model,
                                                 const std::vector<cv::Point2d>& pixels) {
  std::vector<cv::Point2d> out;
  if (pixels.empty()) return out;
  if (model == DistortionModel::fisheye) {
    cv::fisheye::undistortPoints(pixels, out, cv::Mat(cam.K), cam.D);
  } else {
    cv::undistortPoints(pixels, out, cv::Mat(cam.K), cam.D, cv::noArray(), cv::noArray(),
                        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12));
  }
  return out;
}

std::vector<cv::Point2d> project_points(const Camera& cam, DistortionModel model,
                                        const std::vector<cv::Point3d>& points) {
  std::vector<cv::Point2d> out;
  if (points.empty()) return out;
  const cv::Vec3d zero(0, 0, 0);
  if (model == DistortionModel::fisheye) {
    cv::fisheye::projectPoints(points, out, zero, zero, cv::Mat(cam.K), cam.D);
  } else {
    cv::projectPoints(points, zero, zero, cv::Mat(cam.K), cam.D, out);
  }
  return out;
}

}  // namespace binocle
