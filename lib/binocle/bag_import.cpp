#include "binocle/bag_import.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <random>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "binocle/camera_info.hpp"
#include "binocle/run_context.hpp"
#include "binocle/error.hpp"
#include "binocle/interrupt.hpp"

namespace binocle::bag_import {

bool ImportOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (left_topic.empty()) return fail("left_topic: give the left image topic");
  if (right_topic.empty()) return fail("right_topic: give the right image topic");
  if (left_topic == right_topic) return fail("right_topic: must differ from the left topic");
  if (!(sync_tolerance_ms >= 0) || !std::isfinite(sync_tolerance_ms) || sync_tolerance_ms > 1e6)
    return fail("sync_tolerance_ms: must be in [0, 1e6] ms");
  if (sync_on != "header" && sync_on != "log") return fail("sync_on: must be header or log");
  if (camera_info_left.empty() != camera_info_right.empty())
    return fail("camera_info_right: give both camera_info topics or neither");
  return true;
}

json ImportOptions::to_json() const { return *this; }

json ImportSummary::to_json() const {
  return {{"format", "binocle.import/1"},
          {"bag", bag},
          {"storage", format},
          {"output", output},
          {"left_messages", left_messages},
          {"right_messages", right_messages},
          {"pairs", pairs},
          {"unpaired_left", unpaired_left},
          {"unpaired_right", unpaired_right},
          {"max_pair_dt_ms", max_pair_dt_ms},
          {"image_storage", image_storage},
          {"rig", rig},
          {"warnings", warnings}};
}

std::vector<std::pair<size_t, size_t>> pair_stamps(const std::vector<int64_t>& left, const std::vector<int64_t>& right,
                                                   int64_t tolerance_ns) {
  // Candidates within the tolerance, found by a sweep over the right stamps sorted.
  std::vector<size_t> rorder(right.size());
  for (size_t i = 0; i < rorder.size(); ++i) rorder[i] = i;
  std::stable_sort(rorder.begin(), rorder.end(), [&](size_t a, size_t b) { return right[a] < right[b]; });
  struct Cand {
    int64_t dt;
    size_t l, r;
  };
  std::vector<Cand> cands;
  for (size_t l = 0; l < left.size(); ++l) {
    auto lo = std::lower_bound(rorder.begin(), rorder.end(), left[l] - tolerance_ns,
                               [&](size_t r, int64_t v) { return right[r] < v; });
    for (auto it = lo; it != rorder.end() && right[*it] <= left[l] + tolerance_ns; ++it)
      cands.push_back({std::llabs(right[*it] - left[l]), l, *it});
  }
  std::sort(cands.begin(), cands.end(), [&](const Cand& a, const Cand& b) {
    if (a.dt != b.dt) return a.dt < b.dt;
    if (left[a.l] != left[b.l]) return left[a.l] < left[b.l];
    if (a.l != b.l) return a.l < b.l;
    return a.r < b.r;
  });
  std::vector<char> lused(left.size(), 0), rused(right.size(), 0);
  std::vector<std::pair<size_t, size_t>> pairs;
  for (const auto& c : cands) {
    if (lused[c.l] || rused[c.r]) continue;
    lused[c.l] = rused[c.r] = 1;
    pairs.emplace_back(c.l, c.r);
  }
  std::sort(pairs.begin(), pairs.end(), [&](const auto& a, const auto& b) {
    return left[a.first] != left[b.first] ? left[a.first] < left[b.first] : a.first < b.first;
  });
  return pairs;
}

cv::Mat image_to_mat(const ros::Image& m, const std::string& where) {
  struct Enc {
    const char* name;
    int type;
    int bayer;  // cv::COLOR_Bayer*2BGR, or -1
    int convert;  // cv::COLOR_*, or -1
  };
  // ROS names the Bayer pattern by its first 2x2 block; OpenCV by the second row's middle pair.
  static const Enc encs[] = {
      {"mono8", CV_8UC1, -1, -1},        {"8UC1", CV_8UC1, -1, -1},
      {"mono16", CV_16UC1, -1, -1},      {"16UC1", CV_16UC1, -1, -1},
      {"bgr8", CV_8UC3, -1, -1},         {"8UC3", CV_8UC3, -1, -1},
      {"rgb8", CV_8UC3, -1, cv::COLOR_RGB2BGR},
      {"bgra8", CV_8UC4, -1, -1},        {"rgba8", CV_8UC4, -1, cv::COLOR_RGBA2BGRA},
      {"bayer_rggb8", CV_8UC1, cv::COLOR_BayerBG2BGR, -1}, {"bayer_bggr8", CV_8UC1, cv::COLOR_BayerRG2BGR, -1},
      {"bayer_gbrg8", CV_8UC1, cv::COLOR_BayerGR2BGR, -1}, {"bayer_grbg8", CV_8UC1, cv::COLOR_BayerGB2BGR, -1},
  };
  const Enc* e = nullptr;
  for (const auto& c : encs)
    if (m.encoding == c.name) e = &c;
  if (!e)
    throw_bad_input(where, "image encoding '" + m.encoding +
                               "', expected mono8, mono16, bgr8, rgb8, bgra8, rgba8 or bayer_{rggb,bggr,gbrg,grbg}8");
  check_image_size(m.width, m.height, where, "image");
  const size_t row = size_t(m.width) * CV_ELEM_SIZE(e->type);
  if (m.step < row) throw_bad_input(where, "image step " + std::to_string(m.step) + " < width × pixel size " + std::to_string(row));
  if (m.data.size() < size_t(m.step) * (m.height - 1) + row)
    throw_bad_input(where, "image data of " + std::to_string(m.data.size()) + " bytes, expected step × height = " +
                               std::to_string(size_t(m.step) * m.height));
  cv::Mat out(int(m.height), int(m.width), e->type);
  for (int y = 0; y < out.rows; ++y) std::memcpy(out.ptr(y), m.data.data() + size_t(y) * m.step, row);
  if (CV_ELEM_SIZE1(e->type) == 2) {
    const uint16_t one = 1;
    const bool host_big = *reinterpret_cast<const uint8_t*>(&one) == 0;
    if (bool(m.is_bigendian) != host_big)
      for (int y = 0; y < out.rows; ++y) {
        auto* p = out.ptr<uint16_t>(y);
        for (int x = 0; x < out.cols; ++x) p[x] = uint16_t(p[x] >> 8 | p[x] << 8);
      }
  }
  if (e->bayer >= 0) {
    if (m.width < 2 || m.height < 2) throw_bad_input(where, "a Bayer image needs at least 2×2 pixels");
    cv::Mat bgr;
    cv::demosaicing(out, bgr, e->bayer);
    return bgr;
  }
  if (e->convert >= 0) cv::cvtColor(out, out, e->convert);
  return out;
}

Rig rig_from_camera_info(const ros::CameraInfo& l, const ros::CameraInfo& r, const std::string& where) {
  // The messages as camera_info files, one conversion for both (camera_info.hpp). ROS leaves an
  // uncalibrated camera's model and D empty: plumb_bob without distortion.
  auto info = [&](const ros::CameraInfo& c, const char* side) {
    RosCameraInfo out;
    out.path = where + " (" + side + ")";
    out.camera_name = side;
    out.distortion_model = c.distortion_model.empty() ? "plumb_bob" : c.distortion_model;
    out.image_size = cv::Size(int(std::min<uint32_t>(c.width, INT32_MAX)), int(std::min<uint32_t>(c.height, INT32_MAX)));
    for (int i = 0; i < 9; ++i) out.K(i / 3, i % 3) = c.k[size_t(i)], out.R(i / 3, i % 3) = c.r[size_t(i)];
    for (int i = 0; i < 12; ++i) out.P(i / 4, i % 4) = c.p[size_t(i)];
    std::vector<double> d = c.d;
    if (d.empty()) d.assign(out.distortion_model == "plumb_bob" ? 5 : out.distortion_model == "equidistant" ? 4 : 8, 0.0);
    out.D = cv::Mat(d, true).reshape(1, 1);
    check_ros_camera_info(out);
    return out;
  };
  return rig_from_ros_camera_info(info(l, "left"), info(r, "right"));
}

namespace {

// One image message, written as a file in the work directory.
struct Shot {
  int64_t stamp_ns, log_ns;
  fs::path file;     // work file
  std::string ext;   // ".png", ".jpg"
  cv::Size size;
};

std::string compressed_ext(const ros::CompressedImage& m, const std::string& where) {
  // format is "jpeg"/"png", or image_transport's "<encoding>; jpeg compressed <enc>".
  std::string f = m.format;
  std::transform(f.begin(), f.end(), f.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  const bool png_magic = m.data.size() >= 8 && std::memcmp(m.data.data(), "\x89PNG\r\n\x1a\n", 8) == 0;
  const bool jpeg_magic = m.data.size() >= 3 && m.data[0] == 0xFF && m.data[1] == 0xD8 && m.data[2] == 0xFF;
  if (f.find("png") != std::string::npos) {
    if (!png_magic) throw_bad_input(where, "CompressedImage says '" + m.format + "' but its data is not a PNG");
    return ".png";
  }
  if (f.find("jpeg") != std::string::npos || f.find("jpg") != std::string::npos) {
    if (!jpeg_magic) throw_bad_input(where, "CompressedImage says '" + m.format + "' but its data is not a JPEG");
    return ".jpg";
  }
  throw_bad_input(where, "CompressedImage format '" + m.format + "', expected jpeg or png");
}

void write_bytes(const fs::path& p, const uint8_t* data, size_t n) {
  std::ofstream out(p, std::ios::binary);
  out.write(reinterpret_cast<const char*>(data), std::streamsize(n));
  out.close();
  if (!out) throw_bad_input(p.string(), "write failed");
}

// Removes the work directory unless released (every error path leaves nothing).
struct TempDir {
  fs::path path;
  fs::path created_parent;  // the outermost directory made for -o's parent, removed on failure too
  bool keep = false;
  ~TempDir() {
    std::error_code ec;
    if (keep) return;
    if (!path.empty()) fs::remove_all(path, ec);
    if (!created_parent.empty()) fs::remove_all(created_parent, ec);
  }
};

}  // namespace

json list_topics(BagReader& bag, const fs::path& bag_path) {
  json topics = json::array();
  for (const auto& t : bag.topics())
    topics.push_back({{"name", t.name}, {"type", t.type}, {"serialization", t.serialization}, {"count", t.count}});
  return {{"format", "binocle.import-list/1"}, {"bag", bag_path.string()}, {"storage", to_string(bag.format())}, {"topics", topics}};
}

ImportSummary import_bag(BagReader& bag, const fs::path& bag_path, const fs::path& out_arg, const ImportOptions& o,
                         const std::function<void(size_t, size_t)>& progress) {
  fs::path out = out_arg.lexically_normal();
  if (out.filename().empty()) out = out.parent_path();  // "ds/"
  if (out.empty() || out.filename() == "." || out.filename() == "..")
    throw_bad_input(out_arg.string(), "name a new dataset directory for -o");
  std::string why;
  if (!o.validate(&why)) throw Error(ExitCode::usage, why);
  const std::string bag_name = bag_path.string();
  if (fs::exists(out) && !(fs::is_directory(out) && fs::is_empty(out)))
    throw_bad_input(out.string(), "exists and is not an empty directory (remove it or choose another -o)");

  // Topics: present, and of the right types.
  std::map<std::string, BagTopic> topics;
  for (auto& t : bag.topics()) topics[t.name] = t;
  // False when the topic is absent; bad_input when it has another type.
  auto need = [&](const std::string& name, bool camera_info, const char* role) -> bool {
    const auto it = topics.find(name);
    if (it == topics.end()) return false;
    const auto k = ros::kind_of(it->second.type);
    const bool ok = camera_info ? k == ros::Kind::camera_info : k == ros::Kind::image || k == ros::Kind::compressed_image;
    if (!ok)
      throw_bad_input(bag_name, std::string(role) + " topic " + name + " has type " + it->second.type + ", expected " +
                                    (camera_info ? "sensor_msgs/CameraInfo" : "sensor_msgs/Image or sensor_msgs/CompressedImage"));
    return true;
  };
  for (const auto& [topic, role] : {std::pair{o.left_topic, "left"}, std::pair{o.right_topic, "right"}})
    if (!need(topic, false, role))
      throw_bad_input(bag_name, std::string("has no ") + role + " image topic " + topic + " (see --list)");
  ImportSummary s;
  s.bag = bag_name;
  s.format = to_string(bag.format());
  s.output = out_arg.string();
  bool want_rig = !o.camera_info_left.empty();
  if (want_rig) {
    for (const auto& [topic, role] : {std::pair{o.camera_info_left, "left camera_info"}, std::pair{o.camera_info_right, "right camera_info"}})
      if (!need(topic, true, role)) {
        s.warnings.push_back(std::string("no ") + role + " topic " + topic + " in the bag: the dataset has no rig.yaml");
        want_rig = false;
      }
  } else {
    s.warnings.push_back("no camera_info topics given: the dataset has no rig.yaml");
  }
  const size_t total = topics[o.left_topic].count + topics[o.right_topic].count;

  // Work directory beside the output, renamed onto it at the end.
  const fs::path parent = out.has_parent_path() ? out.parent_path() : fs::path(".");
  TempDir work;
  for (fs::path p = parent; !p.empty() && !fs::exists(p); p = p.parent_path()) work.created_parent = p;
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw_bad_input(parent.string(), "cannot create: " + ec.message());
  {
    std::random_device rd;
    for (int attempt = 0; attempt < 100 && work.path.empty(); ++attempt) {
      const fs::path p = parent / ("." + out.filename().string() + ".import-" + std::to_string(rd() % 1000000));
      if (fs::create_directory(p, ec)) work.path = p;
    }
    if (work.path.empty()) throw_bad_input(parent.string(), "cannot write in " + parent.string() + ": " + ec.message());
  }
  const fs::path raw = work.path / ".raw";
  fs::create_directories(raw);

  std::vector<Shot> shots[2];
  std::optional<ros::CameraInfo> info[2];
  bool info_changed[2] = {false, false};
  size_t done = 0;
  std::set<std::string> wanted{o.left_topic, o.right_topic};
  if (want_rig) wanted.insert({o.camera_info_left, o.camera_info_right});
  bag.read(wanted, [&](const BagMessage& m) {
    throw_if_interrupted();
    if (want_rig && (m.topic == o.camera_info_left || m.topic == o.camera_info_right)) {
      const int side = m.topic == o.camera_info_left ? 0 : 1;
      if (const auto* ci = std::get_if<ros::CameraInfo>(&m.msg)) {
        if (!info[side]) {
          info[side] = *ci;
        } else if (!info_changed[side] && (ci->k != info[side]->k || ci->d != info[side]->d || ci->r != info[side]->r ||
                                           ci->p != info[side]->p)) {
          info_changed[side] = true;
          s.warnings.push_back(m.topic + " changes during the recording; rig.yaml is made from its first message");
        }
      }
      return;
    }
    const int side = m.topic == o.left_topic ? 0 : 1;
    const std::string where = bag_name + ": " + m.topic + " message " + std::to_string(shots[side].size());
    Shot shot;
    shot.log_ns = m.log_time_ns;
    const fs::path base = raw / ((side ? "r" : "l") + std::to_string(shots[side].size()));
    if (const auto* img = std::get_if<ros::Image>(&m.msg)) {
      shot.stamp_ns = img->header.stamp.ns();
      const cv::Mat mat = image_to_mat(*img, where);
      shot.size = mat.size();
      shot.ext = ".png";
      shot.file = base.string() + shot.ext;
      if (!cv::imwrite(shot.file.string(), mat)) throw_bad_input(shot.file.string(), "PNG write failed");
    } else if (const auto* c = std::get_if<ros::CompressedImage>(&m.msg)) {
      shot.stamp_ns = c->header.stamp.ns();
      shot.ext = compressed_ext(*c, where);
      shot.file = base.string() + shot.ext;
      write_bytes(shot.file, c->data.data(), c->data.size());
    } else {
      throw_bad_input(where, "expected a decoded sensor_msgs Image or CompressedImage");
    }
    shots[side].push_back(std::move(shot));
    ++done;
    if (progress) progress(done, std::max(total, done));
  });
  s.left_messages = shots[0].size();
  s.right_messages = shots[1].size();
  if (shots[0].empty() || shots[1].empty())
    throw_bad_input(bag_name, "no messages on " + (shots[0].empty() ? o.left_topic : o.right_topic));

  const bool by_log = o.sync_on == "log";
  auto key = [&](const Shot& sh) { return by_log ? sh.log_ns : sh.stamp_ns; };
  std::vector<int64_t> stamps[2];
  for (int k = 0; k < 2; ++k) {
    const std::string& topic = k ? o.right_topic : o.left_topic;
    for (const auto& sh : shots[k]) stamps[k].push_back(key(sh));
    if (!by_log && std::all_of(stamps[k].begin(), stamps[k].end(), [](int64_t t) { return t == 0; }))
      throw_bad_input(bag_name, "every " + topic + " header stamp is 0 (the driver does not stamp its images): "
                                "pair by the recorder's receive time with --sync-on log");
    std::vector<int64_t> sorted = stamps[k];
    std::sort(sorted.begin(), sorted.end());
    size_t dup = 0;
    for (size_t i = 1; i < sorted.size(); ++i) dup += sorted[i] == sorted[i - 1];
    if (dup)
      s.warnings.push_back(std::to_string(dup) + " " + topic + " image(s) share their " + (by_log ? "log time" : "header stamp") +
                           " with another: their pairing is ambiguous");
  }
  const auto pairs = pair_stamps(stamps[0], stamps[1], int64_t(std::llround(o.sync_tolerance_ms * 1e6)));
  s.pairs = pairs.size();
  s.unpaired_left = shots[0].size() - pairs.size();
  s.unpaired_right = shots[1].size() - pairs.size();
  if (pairs.empty())
    throw Error(ExitCode::job_failed, bag_name + ": no left and right stamps within " +
                                          std::to_string(o.sync_tolerance_ms) + " ms (--sync-tolerance-ms)");
  if (s.unpaired_left || s.unpaired_right)
    s.warnings.push_back(std::to_string(s.unpaired_left) + " left and " + std::to_string(s.unpaired_right) +
                         " right image(s) without a partner within " + std::to_string(o.sync_tolerance_ms) +
                         " ms were left out");

  // Frames: renamed into left/ right/; a pair whose files differ in format is made PNG on both
  // sides (datasets pair images by identical file name).
  fs::create_directories(work.path / "left");
  fs::create_directories(work.path / "right");
  std::set<std::string> storage;
  JsonLinesWriter frames((work.path / "frames.jsonl").string());
  const int64_t t0 = key(shots[0][pairs.front().first]);
  for (size_t i = 0; i < pairs.size(); ++i) {
    Shot* sh[2] = {&shots[0][pairs[i].first], &shots[1][pairs[i].second]};
    char name[24];
    std::snprintf(name, sizeof name, "%06zu", i);
    if (sh[0]->ext != sh[1]->ext) {
      for (Shot* x : sh)
        if (x->ext != ".png") {
          const cv::Mat img = read_image(x->file, cv::IMREAD_UNCHANGED);
          const fs::path png = fs::path(x->file).replace_extension(".png");
          if (!cv::imwrite(png.string(), img)) throw_bad_input(png.string(), "PNG write failed");
          x->file = png;
          x->ext = ".png";
        }
    }
    storage.insert(sh[0]->ext);
    const std::string lrel = "left/" + std::string(name) + sh[0]->ext, rrel = "right/" + std::string(name) + sh[1]->ext;
    fs::rename(sh[0]->file, work.path / lrel);
    fs::rename(sh[1]->file, work.path / rrel);
    const double dt_ms = double(key(*sh[1]) - key(*sh[0])) / 1e6;
    s.max_pair_dt_ms = std::max(s.max_pair_dt_ms, std::abs(dt_ms));
    frames.write({{"frame", name},
                  {"t", double(key(*sh[0]) - t0) / 1e9},
                  {"left", lrel},
                  {"right", rrel},
                  {"stamp_left_ns", sh[0]->stamp_ns},
                  {"stamp_right_ns", sh[1]->stamp_ns},
                  {"log_time_left_ns", sh[0]->log_ns},
                  {"log_time_right_ns", sh[1]->log_ns},
                  {"pair_dt_ms", dt_ms}});
  }
  frames.close();
  s.image_storage = storage.size() > 1 ? "mixed" : *storage.begin() == ".jpg" ? "jpeg" : "png";
  fs::remove_all(raw);

  if (want_rig) {
    if (!info[0] || !info[1]) {
      s.warnings.push_back(std::string("no decodable message on ") + (info[0] ? o.camera_info_right : o.camera_info_left) +
                           ": the dataset has no rig.yaml");
    } else {
      for (const auto* ci : {&*info[0], &*info[1]})
        if (ci->binning_x > 1 || ci->binning_y > 1 || ci->roi_width > 0 || ci->roi_height > 0)
          s.warnings.push_back("camera_info binning/roi are ignored: rig.yaml describes the full-resolution sensor");
      const Rig rig = rig_from_camera_info(*info[0], *info[1], bag_name + ": " + o.camera_info_left + ", " + o.camera_info_right);
      if (rig.image_size != shots[0][pairs.front().first].size && !shots[0][pairs.front().first].size.empty())
        s.warnings.push_back("camera_info size " + std::to_string(rig.image_size.width) + "x" +
                             std::to_string(rig.image_size.height) + " differs from the images'");
      save_rig(work.path / "rig.yaml", rig, provenance().to_line());
      s.rig = true;
    }
  }
  throw_if_interrupted();
  if (fs::exists(out)) fs::remove(out);  // an empty directory
  fs::rename(work.path, out, ec);
  if (ec) throw_bad_input(out.string(), "cannot rename the imported dataset into place: " + ec.message());
  work.keep = true;
  return s;
}

}  // namespace binocle::bag_import
