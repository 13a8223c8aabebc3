// Depth models and measured pairs on disk: the model YAML read and written, pairs from CSV or
// JSON Lines screened.
#include "binocle/depth_model.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>

#include <opencv2/core.hpp>
#include <spdlog/spdlog.h>

#include "binocle/error.hpp"
#include "binocle/input_path.hpp"
#include "binocle/run_context.hpp"
#include "binocle/yaml_file.hpp"

namespace binocle {
namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

bool parse_double(const std::string& text, double* out) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  try {
    size_t used = 0;
    *out = std::stod(t, &used);
    return used == t.size();
  } catch (const std::exception&) {
    return false;
  }
}

}  // namespace

namespace {

DepthModel read_depth_model(const fs::path& path) {
  const std::string name = path.string();
  const cv::FileStorage fsr = open_yaml_file(path, "a depth model YAML");
  std::string format, model;
  fsr["format"] >> format;
  if (format != "binocle.depth_model/1")
    throw_bad_input(name, "format: expected \"binocle.depth_model/1\", got \"" + format + "\"");
  fsr["model"] >> model;
  DepthModel m;
  if (model == "polynomial") {
    m.kind = DepthModelKind::polynomial;
  } else if (model == "inverse") {
    m.kind = DepthModelKind::inverse;
  } else {
    throw_bad_input(name, "model: expected polynomial or inverse, got \"" + model + "\"");
  }
  const cv::FileNode coeffs = fsr["coefficients"];
  if (coeffs.empty() || !coeffs.isSeq()) throw_bad_input(name, "coefficients: missing or not a list");
  for (const auto& c : coeffs) m.coefficients.push_back(double(c));
  if (m.kind == DepthModelKind::polynomial) {
    if (fsr["degree"].empty()) throw_bad_input(name, "degree: missing");
    m.degree = int(fsr["degree"]);
  } else {
    m.with_offset = m.coefficients.size() == 3;
  }
  if (!fsr["min_disparity_px"].empty()) m.min_disparity_px = double(fsr["min_disparity_px"]);
  if (!fsr["max_disparity_px"].empty()) m.max_disparity_px = double(fsr["max_disparity_px"]);
  std::string why;
  if (!m.validate(&why)) throw_bad_input(name, why);
  return m;
}

}  // namespace

DepthModel load_depth_model(const fs::path& path) {
  try {
    return read_depth_model(path);
  } catch (const cv::Exception& e) {
    std::string err = e.err;
    std::replace(err.begin(), err.end(), '\n', ' ');
    throw_bad_input(path.string(), "malformed depth model: " + err);
  }
}

void save_depth_model(const fs::path& path, const DepthModel& model, const json& scores,
                      const std::string& provenance) {
  std::string why;
  if (!model.validate(&why)) throw Error(ExitCode::internal, "save_depth_model: " + why);
  write_atomically(path, [&](const fs::path& tmp) {
    cv::FileStorage out(tmp.string(), cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    out.writeComment(model.kind == DepthModelKind::polynomial
                         ? "Z_mm = sum_i coefficients[i] * d_px^i"
                         : (model.with_offset ? "Z_mm = k / (d_px - d0) + c; coefficients = [k, d0, c]"
                                              : "Z_mm = k / (d_px - d0); coefficients = [k, d0]"));
    out << "format" << "binocle.depth_model/1";
    out << "model" << (model.kind == DepthModelKind::polynomial ? "polynomial" : "inverse");
    out << "name" << model.name();
    if (model.kind == DepthModelKind::polynomial) out << "degree" << model.degree;
    out << "coefficients" << "[";
    for (double c : model.coefficients) out << c;
    out << "]";
    out << "min_disparity_px" << model.min_disparity_px;
    out << "max_disparity_px" << model.max_disparity_px;
    if (scores.is_object() && !scores.empty()) {
      // Scalars only, one level of nesting flattened ("cv": {"mae_mm"} -> cv_mae_mm). (A JSON
      // string would not do: FileStorage reads a leading '{' as the start of a map.)
      out << "scores" << "{";
      std::function<void(const std::string&, const json&)> put = [&](const std::string& key, const json& v) {
        if (v.is_object()) {
          for (const auto& [k, x] : v.items()) put(key + "_" + k, x);
        } else if (v.is_boolean()) {
          out << key << int(v.get<bool>());
        } else if (v.is_number_integer()) {
          out << key << v.get<int>();
        } else if (v.is_number()) {
          out << key << v.get<double>();
        } else if (v.is_string()) {
          out << key << v.get<std::string>();
        }
      };
      for (const auto& [k, x] : scores.items())
        if (!x.is_array() && !x.is_null()) put(k, x);
      out << "}";
    }
    if (!provenance.empty()) out << "meta" << provenance;
    out.release();
  });
}

// --- Reading pairs ----------------------------------------------------------------------

SampleReadResult screen_depth_samples(std::vector<DepthSample> samples) {
  SampleReadResult r;
  for (auto& s : samples) {
    if (!std::isfinite(s.disparity_px) || s.disparity_px <= 0 || s.disparity_px > kMaxSampleDisparityPx) {
      ++r.rejected_disparity;
      r.rejected_sources.push_back(s.source);
    } else if (!std::isfinite(s.distance_mm) || s.distance_mm <= 0 || s.distance_mm > kMaxSampleDistanceMm) {
      ++r.rejected_distance;
      r.rejected_sources.push_back(s.source);
    } else {
      r.samples.push_back(std::move(s));
    }
  }
  return r;
}

SampleReadResult read_depth_samples(std::istream& in, const std::string& name, bool jsonl) {
  std::vector<DepthSample> raw;
  std::string line;
  int lineno = 0;
  bool header_allowed = true;
  auto where = [&] { return "line " + std::to_string(lineno); };
  while (std::getline(in, line)) {
    ++lineno;
    const std::string t = trim(jsonl ? line : line.substr(0, line.find('#')));  // CSV: '#' starts a comment
    if (t.empty() || t[0] == '#') continue;
    DepthSample s;
    s.source = name + ":" + std::to_string(lineno);
    if (jsonl) {
      const json j = parse_json(t, name + ": " + where());
      auto field = [&](const char* a, const char* b, double* v) {
        const json* f = j.contains(a) ? &j[a] : (j.contains(b) ? &j[b] : nullptr);
        if (!f || !f->is_number())
          throw_bad_input(name, where() + ": expected a number in \"" + std::string(a) + "\" (or \"" + b + "\")");
        *v = f->get<double>();
      };
      if (!j.is_object()) throw_bad_input(name, where() + ": expected a JSON object");
      field("disparity_px", "disparity", &s.disparity_px);
      field("distance_mm", "distance", &s.distance_mm);
    } else {
      std::vector<std::string> cells;
      std::stringstream ss(t);
      std::string cell;
      while (std::getline(ss, cell, ',')) cells.push_back(trim(cell));
      if (!t.empty() && t.back() == ',') cells.push_back("");
      double a = 0, b = 0;
      const bool ok = cells.size() == 2 && parse_double(cells[0], &a) && parse_double(cells[1], &b);
      if (!ok) {
        // The first non-comment line may be a header of names.
        const bool names = cells.size() == 2 && !parse_double(cells[0], &a) && !parse_double(cells[1], &b) &&
                           !cells[0].empty() && !cells[1].empty();
        if (header_allowed && names) {
          header_allowed = false;
          continue;
        }
        throw_bad_input(name, where() + ": expected \"disparity_px,distance_mm\" (two numbers), got \"" + t + "\"");
      }
      s.disparity_px = a;
      s.distance_mm = b;
    }
    header_allowed = false;
    raw.push_back(std::move(s));
  }
  if (in.bad()) throw_bad_input(name, "read error");
  return screen_depth_samples(std::move(raw));
}

SampleReadResult read_depth_samples(const std::string& path_or_dash) {
  if (path_or_dash == "-") {
    std::stringstream buf;
    buf << std::cin.rdbuf();
    const std::string text = buf.str();
    const auto first = text.find_first_not_of(" \t\r\n");
    const bool jsonl = first != std::string::npos && text[first] == '{';
    std::istringstream in(text);
    return read_depth_samples(in, "<stdin>", jsonl);
  }
  const fs::path p(path_or_dash);
  std::ifstream in(p);
  if (!in) throw_bad_input(path_or_dash, fs::exists(p) ? "cannot be read" : "no such file");
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  bool jsonl = ext == ".jsonl" || ext == ".json" || ext == ".ndjson";
  if (ext != ".csv" && !jsonl) {
    const int c = in.peek();
    jsonl = c == '{';
  }
  return read_depth_samples(in, path_or_dash, jsonl);
}

}  // namespace binocle
