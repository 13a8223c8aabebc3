#include "binocle/dataset.hpp"

#include <algorithm>
#include <map>

#include <opencv2/core/utility.hpp>

#include "binocle/error.hpp"

namespace binocle {
namespace {

bool is_image_file(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  static const char* exts[] = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".pfm"};
  return std::any_of(std::begin(exts), std::end(exts), [&](const char* e) { return ext == e; });
}

}  // namespace

std::vector<fs::path> list_images(const std::string& dir_or_glob) {
  std::vector<fs::path> out;
  if (fs::is_directory(dir_or_glob)) {
    for (const auto& e : fs::directory_iterator(dir_or_glob))
      if (e.is_regular_file() && is_image_file(e.path())) out.push_back(e.path());
  } else if (dir_or_glob.find_first_of("*?[") != std::string::npos) {
    std::vector<cv::String> matches;
    cv::glob(dir_or_glob, matches, false);
    for (const auto& m : matches)
      if (is_image_file(m)) out.emplace_back(m);
  } else if (fs::exists(dir_or_glob)) {
    throw_bad_input(dir_or_glob, "is a file, expected a directory or a glob pattern");
  } else {
    throw_bad_input(dir_or_glob, "no such directory");
  }
  if (out.empty()) throw_bad_input(dir_or_glob, "no images found");
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<std::pair<fs::path, fs::path>> pair_by_name(const std::vector<fs::path>& left,
                                                        const std::vector<fs::path>& right) {
  std::map<std::string, fs::path> r;
  for (const auto& p : right) r[p.filename().string()] = p;
  std::vector<std::pair<fs::path, fs::path>> pairs;
  // Names may differ by a left/right token (left01.jpg ~ right01.jpg); try that too.
  auto partner_name = [](std::string name) {
    for (auto [a, b] : {std::pair{"left", "right"}, std::pair{"Left", "Right"}, std::pair{"L", "R"}}) {
      const auto pos = name.find(a);
      if (pos != std::string::npos) return name.replace(pos, std::string(a).size(), b);
    }
    return name;
  };
  for (const auto& p : left) {
    const std::string name = p.filename().string();
    auto it = r.find(name);
    if (it == r.end()) it = r.find(partner_name(name));
    if (it == r.end()) throw_bad_input(p.string(), "has no partner of the same name in the right images");
    pairs.emplace_back(p, it->second);
    r.erase(it);
  }
  if (!r.empty()) throw_bad_input(r.begin()->second.string(), "has no partner of the same name in the left images");
  return pairs;
}

Dataset open_dataset(const fs::path& root) {
  if (!fs::is_directory(root)) throw_bad_input(root.string(), "not a dataset directory");
  Dataset ds;
  ds.root = root;
  if (fs::exists(root / "rig.yaml")) ds.rig_path = root / "rig.yaml";
  if (!fs::is_directory(root / "left")) throw_bad_input(root.string(), "dataset has no left/ directory");
  const auto left = list_images((root / "left").string());
  ds.stereo = fs::is_directory(root / "right");
  std::vector<std::pair<fs::path, fs::path>> pairs;
  if (ds.stereo) {
    pairs = pair_by_name(left, list_images((root / "right").string()));
  } else {
    for (const auto& l : left) pairs.emplace_back(l, fs::path());
  }
  std::map<std::string, json> records;
  if (fs::exists(root / "frames.jsonl")) {
    JsonLinesReader reader((root / "frames.jsonl").string());
    while (auto r = reader.next()) {
      if (r->contains("frame") && (*r)["frame"].is_string()) records[(*r)["frame"].get<std::string>()] = *r;
    }
  }
  int index = 0;
  for (const auto& [l, r] : pairs) {
    Frame f;
    f.index = index++;
    f.name = l.stem().string();
    f.left = l;
    f.right = r;
    if (auto it = records.find(f.name); it != records.end()) f.record = it->second;
    ds.frames.push_back(std::move(f));
  }
  return ds;
}

std::string PipelineRecord::str(const std::string& key) const {
  if (!has(key)) return "";
  if (!j[key].is_string()) throw_bad_input("", "field '" + key + "' must be a string");
  return j[key].get<std::string>();
}

}  // namespace binocle
