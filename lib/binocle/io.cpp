#include "binocle/io.hpp"

#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <unistd.h>

#include "binocle/error.hpp"

namespace binocle {
namespace {

fs::path temporary_beside(const fs::path& path) {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  const auto parent = path.parent_path();
  const std::string name = "." + path.stem().string() + ".tmp" + std::to_string(::getpid()) + "_" +
                           std::to_string(rng() % 1000000) + path.extension().string();
  return parent.empty() ? fs::path(name) : parent / name;
}

void ensure_parent(const fs::path& path) {
  const auto parent = path.parent_path();
  if (!parent.empty() && !fs::exists(parent)) {
    std::error_code ec;
    fs::create_directories(parent, ec);
    if (ec) throw_bad_input(parent.string(), "cannot create directory: " + ec.message());
  }
}

}  // namespace

void write_atomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write) {
  ensure_parent(path);
  const fs::path tmp = temporary_beside(path);
  try {
    write(tmp);
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) throw_bad_input(path.string(), "cannot write: " + ec.message());
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

void write_text_atomically(const fs::path& path, const std::string& text) {
  write_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    out << text;
    out.flush();
    if (!out) throw_bad_input(path.string(), "cannot write file");
  });
}

cv::Mat read_image(const fs::path& path, int imread_flags) {
  if (!fs::exists(path)) throw_bad_input(path.string(), "no such file");
  if (fs::is_directory(path)) throw_bad_input(path.string(), "is a directory, not an image");
  cv::Mat image;
  try {
    image = cv::imread(path.string(), imread_flags);
  } catch (const cv::Exception& e) {
    throw_bad_input(path.string(), "cannot decode image");
  }
  if (image.empty()) throw_bad_input(path.string(), "cannot decode image (corrupt or not an image)");
  return image;
}

void write_image(const fs::path& path, const cv::Mat& image) {
  write_atomically(path, [&](const fs::path& tmp) {
    bool ok = false;
    try {
      ok = cv::imwrite(tmp.string(), image);
    } catch (const cv::Exception& e) {
      throw_bad_input(path.string(), std::string("cannot encode image: ") + e.err);
    }
    if (!ok) throw_bad_input(path.string(), "cannot write image (unknown extension or unwritable)");
  });
}

// ---------- PFM ----------

void write_pfm(std::ostream& out, const cv::Mat& image) {
  CV_Assert(image.depth() == CV_32F && (image.channels() == 1 || image.channels() == 3));
  out << (image.channels() == 3 ? "PF" : "Pf") << "\n" << image.cols << " " << image.rows << "\n-1\n";
  const size_t row_bytes = size_t(image.cols) * image.channels() * sizeof(float);
  for (int y = image.rows - 1; y >= 0; --y) {
    out.write(reinterpret_cast<const char*>(image.ptr<float>(y)), std::streamsize(row_bytes));
  }
}

void write_pfm(const fs::path& path, const cv::Mat& image) {
  write_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    write_pfm(out, image);
    out.flush();
    if (!out) throw_bad_input(path.string(), "cannot write file");
  });
}

cv::Mat read_pfm(std::istream& in, const std::string& name) {
  std::string magic;
  in >> magic;
  if (magic != "Pf" && magic != "PF") throw_bad_input(name, "not a PFM file (magic '" + magic.substr(0, 8) + "')");
  long width = 0, height = 0;
  double scale = 0;
  in >> width >> height >> scale;
  if (!in || width <= 0 || height <= 0 || width > 100000 || height > 100000 || scale == 0 ||
      !std::isfinite(scale))
    throw_bad_input(name, "malformed PFM header");
  in.get();  // the single whitespace after the scale
  const int channels = magic == "PF" ? 3 : 1;
  cv::Mat image(int(height), int(width), CV_MAKETYPE(CV_32F, channels));
  const size_t row_bytes = size_t(width) * channels * sizeof(float);
  const bool file_little = scale < 0;
  const bool host_little = std::endian::native == std::endian::little;
  for (int y = int(height) - 1; y >= 0; --y) {
    in.read(reinterpret_cast<char*>(image.ptr<float>(y)), std::streamsize(row_bytes));
    if (size_t(in.gcount()) != row_bytes) throw_bad_input(name, "truncated PFM data");
    if (file_little != host_little) {
      auto* p = reinterpret_cast<uint32_t*>(image.ptr<float>(y));
      for (size_t i = 0; i < size_t(width) * channels; ++i) p[i] = __builtin_bswap32(p[i]);
    }
  }
  return image;
}

cv::Mat read_pfm(const fs::path& path) {
  if (!fs::exists(path)) throw_bad_input(path.string(), "no such file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw_bad_input(path.string(), "cannot open file");
  return read_pfm(in, path.string());
}

// ---------- 16-bit PNG disparity ----------

void write_disparity_png16(const fs::path& path, const cv::Mat& disparity) {
  CV_Assert(disparity.type() == CV_32FC1);
  cv::Mat out(disparity.size(), CV_16UC1);
  for (int y = 0; y < disparity.rows; ++y) {
    const float* d = disparity.ptr<float>(y);
    uint16_t* o = out.ptr<uint16_t>(y);
    for (int x = 0; x < disparity.cols; ++x) {
      const float v = d[x];
      o[x] = (std::isfinite(v) && v > 0) ? uint16_t(std::clamp(std::lround(v * 256.0f), 1L, 65535L)) : 0;
    }
  }
  write_image(path, out);
}

cv::Mat read_disparity_png16(const fs::path& path) {
  cv::Mat raw = read_image(path, cv::IMREAD_UNCHANGED);
  if (raw.type() != CV_16UC1) throw_bad_input(path.string(), "not a 16-bit single-channel PNG disparity");
  cv::Mat d(raw.size(), CV_32FC1);
  for (int y = 0; y < raw.rows; ++y) {
    const uint16_t* r = raw.ptr<uint16_t>(y);
    float* o = d.ptr<float>(y);
    for (int x = 0; x < raw.cols; ++x)
      o[x] = r[x] == 0 ? std::numeric_limits<float>::infinity() : float(r[x]) / 256.0f;
  }
  return d;
}

cv::Mat read_disparity(const fs::path& path) {
  const auto ext = path.extension().string();
  if (ext == ".pfm" || ext == ".PFM") {
    cv::Mat d = read_pfm(path);
    if (d.channels() != 1) throw_bad_input(path.string(), "a disparity PFM must have one channel");
    return d;
  }
  if (ext == ".png" || ext == ".PNG") return read_disparity_png16(path);
  throw_bad_input(path.string(), "unknown disparity format (expected .pfm or 16-bit .png)");
}

// ---------- PLY ----------

void write_ply(const fs::path& path, const PointCloud& cloud, const std::string& comment) {
  const bool colored = !cloud.colors_bgr.empty();
  CV_Assert(!colored || cloud.colors_bgr.size() == cloud.points.size());
  write_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    out << "ply\nformat binary_little_endian 1.0\n";
    if (!comment.empty()) out << "comment " << comment << "\n";
    out << "element vertex " << cloud.points.size() << "\n"
        << "property float x\nproperty float y\nproperty float z\n";
    if (colored) out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    out << "end_header\n";
    for (size_t i = 0; i < cloud.points.size(); ++i) {
      const cv::Point3f& p = cloud.points[i];
      out.write(reinterpret_cast<const char*>(&p.x), sizeof(float) * 3);
      if (colored) {
        const cv::Vec3b& c = cloud.colors_bgr[i];
        const unsigned char rgb[3] = {c[2], c[1], c[0]};
        out.write(reinterpret_cast<const char*>(rgb), 3);
      }
    }
    out.flush();
    if (!out) throw_bad_input(path.string(), "cannot write file");
  });
}

PointCloud read_ply(const fs::path& path) {
  if (!fs::exists(path)) throw_bad_input(path.string(), "no such file");
  std::ifstream in(path, std::ios::binary);
  std::string line;
  std::getline(in, line);
  if (line != "ply") throw_bad_input(path.string(), "not a PLY file");
  size_t count = 0;
  bool colored = false, binary = false, header_done = false;
  int float_props = 0;
  while (std::getline(in, line)) {
    if (line.rfind("format binary_little_endian", 0) == 0) binary = true;
    else if (line.rfind("element vertex ", 0) == 0) count = std::stoull(line.substr(15));
    else if (line.rfind("property float ", 0) == 0) ++float_props;
    else if (line.rfind("property uchar ", 0) == 0) colored = true;
    else if (line == "end_header") { header_done = true; break; }
  }
  if (!header_done || !binary || float_props != 3)
    throw_bad_input(path.string(), "unsupported PLY (expected binary_little_endian xyz[rgb] as written by binocle)");
  PointCloud cloud;
  cloud.points.resize(count);
  if (colored) cloud.colors_bgr.resize(count);
  for (size_t i = 0; i < count; ++i) {
    in.read(reinterpret_cast<char*>(&cloud.points[i].x), sizeof(float) * 3);
    if (colored) {
      unsigned char rgb[3];
      in.read(reinterpret_cast<char*>(rgb), 3);
      cloud.colors_bgr[i] = cv::Vec3b(rgb[2], rgb[1], rgb[0]);
    }
    if (!in) throw_bad_input(path.string(), "truncated PLY data");
  }
  return cloud;
}

// ---------- JSON ----------

json read_json(const fs::path& path) {
  std::ifstream file;
  std::istream* in = &std::cin;
  if (path != "-") {
    if (!fs::exists(path)) throw_bad_input(path.string(), "no such file");
    file.open(path);
    if (!file) throw_bad_input(path.string(), "cannot open file");
    in = &file;
  }
  try {
    return json::parse(*in);
  } catch (const json::parse_error& e) {
    throw_bad_input(path.string(), std::string("malformed JSON: ") + e.what());
  }
}

void write_json(const fs::path& path, const json& value, int indent) {
  if (path == "-") {
    std::cout << value.dump(indent) << "\n" << std::flush;
    return;
  }
  write_text_atomically(path, value.dump(indent) + "\n");
}

JsonLinesReader::JsonLinesReader(const std::string& path) : name_(path == "-" ? "<stdin>" : path) {
  if (path == "-") {
    in_ = &std::cin;
  } else {
    if (!fs::exists(path)) throw_bad_input(path, "no such file");
    owned_ = std::make_unique<std::ifstream>(path);
    if (!*owned_) throw_bad_input(path, "cannot open file");
    in_ = owned_.get();
  }
}
JsonLinesReader::~JsonLinesReader() = default;

std::optional<json> JsonLinesReader::next() {
  std::string line;
  while (std::getline(*in_, line)) {
    ++line_;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    try {
      return json::parse(line);
    } catch (const json::parse_error& e) {
      throw_bad_input(name_, "line " + std::to_string(line_) + ": malformed JSON record: " + e.what());
    }
  }
  return std::nullopt;
}

JsonLinesWriter::JsonLinesWriter(const std::string& path) {
  if (path == "-") {
    out_ = &std::cout;
  } else {
    target_ = path;
    ensure_parent(target_);
    tmp_ = temporary_beside(target_);
    owned_ = std::make_unique<std::ofstream>(tmp_);
    if (!*owned_) throw_bad_input(path, "cannot write file");
    out_ = owned_.get();
  }
}

JsonLinesWriter::~JsonLinesWriter() {
  if (owned_) {
    owned_.reset();
    std::error_code ignored;
    fs::remove(tmp_, ignored);
  }
}

void JsonLinesWriter::write(const json& record) {
  (*out_) << record.dump() << '\n';
  out_->flush();
  if (!*out_) throw_bad_input(target_.empty() ? "<stdout>" : target_.string(), "write failed");
}

void JsonLinesWriter::close() {
  if (!owned_) return;
  owned_->flush();
  const bool ok = bool(*owned_);
  owned_.reset();
  std::error_code ec;
  if (ok) fs::rename(tmp_, target_, ec);
  if (!ok || ec) {
    fs::remove(tmp_, ec);
    throw_bad_input(target_.string(), "cannot write file");
  }
}

json to_json(const cv::Mat& m_in) {
  cv::Mat m;
  m_in.convertTo(m, CV_64F);
  json rows = json::array();
  for (int r = 0; r < m.rows; ++r) {
    json row = json::array();
    for (int c = 0; c < m.cols * m.channels(); ++c) row.push_back(m.ptr<double>(r)[c]);
    rows.push_back(row);
  }
  return rows;
}

cv::Mat mat_from_json(const json& j, const std::string& what) {
  if (!j.is_array() || j.empty()) throw_bad_input("", what + ": expected a non-empty array of rows");
  const bool nested = j[0].is_array();
  const int rows = nested ? int(j.size()) : 1;
  const int cols = nested ? int(j[0].size()) : int(j.size());
  cv::Mat m(rows, cols, CV_64F);
  for (int r = 0; r < rows; ++r) {
    const json& row = nested ? j[r] : j;
    if (!row.is_array() || int(row.size()) != cols) throw_bad_input("", what + ": rows of unequal length");
    for (int c = 0; c < cols; ++c) {
      if (!row[c].is_number()) throw_bad_input("", what + ": non-numeric entry");
      m.at<double>(r, c) = row[c].get<double>();
    }
  }
  return m;
}

}  // namespace binocle
