#include "binocle/inputs.hpp"

#include "binocle/error.hpp"
#include "binocle/input_path.hpp"

namespace binocle {
namespace {

bool is_glob(const std::string& s) { return s.find_first_of("*?[") != std::string::npos; }

bool is_records_file(const std::string& s) {
  const std::string ext = fs::path(s).extension().string();
  return ext == ".jsonl" || ext == ".ndjson";
}

std::string fallback_name(const fs::path& left, int index) {
  return !left.empty() ? left.stem().string() : cv::format("%06d", index);
}

// A dataset's laser-off frame: frames.jsonl's `key` (relative to the dataset), else <dir>/<file name>.
fs::path laser_off(const Dataset& ds, const json& record, const char* key, const fs::path& image) {
  if (record.contains(key) && record[key].is_string()) {
    const fs::path p = record[key].get<std::string>();
    return p.is_relative() ? ds.root / p : p;
  }
  if (image.empty()) return {};
  const fs::path p = image.parent_path().parent_path() / key / image.filename();
  return input_path_kind(p) != PathKind::missing ? p : fs::path();
}

}  // namespace

std::string rig_for(const std::string& explicit_rig, const std::string& record_rig) {
  return explicit_rig.empty() ? record_rig : explicit_rig;
}

Inputs::Inputs(const std::vector<std::string>& args, const InputOptions& options) : options_(options) {
  if (args.empty() || args.size() > 2) throw Error(ExitCode::usage, "give LEFT [RIGHT], a dataset directory or - (see --help)");
  if (args.size() == 1 && (args[0] == "-" || is_records_file(args[0]))) {
    kind_ = Kind::records;
    reader_ = std::make_unique<JsonLinesReader>(args[0]);
    return;
  }
  if (args.size() == 1 && fs::is_directory(args[0])) {
    kind_ = Kind::dataset;
    dataset_ = open_dataset(args[0]);
    const Dataset& ds = *dataset_;
    if (options.need_right && !ds.stereo) throw_bad_input(args[0], "dataset has no right/ directory");
    const std::string rig = rig_for(options.rig, ds.rig_path ? ds.rig_path->string() : "");
    for (const Frame& f : ds.frames) {
      InputFrame in{f.index, f.name, f.left, f.right, laser_off(ds, f.record, "left_off", f.left), {}, rig, f.record,
                    f.left.string()};
      if (!f.right.empty()) in.right_off = laser_off(ds, f.record, "right_off", f.right);
      frames_.push_back(std::move(in));
    }
    return;
  }
  if (args.size() == 2 && (fs::is_directory(args[0]) || fs::is_directory(args[1]) || is_glob(args[0]))) {
    kind_ = Kind::image_dirs;
    int i = 0;
    for (const auto& [l, r] : pair_by_name(list_images(args[0]), list_images(args[1]))) {
      frames_.push_back({i, l.stem().string(), l, r, {}, {}, options.rig, json::object(), l.string()});
      ++i;
    }
    return;
  }
  if (args.size() == 1 && options.need_right) throw_bad_input(args[0], "not a dataset directory");
  kind_ = Kind::images;
  InputFrame in{0, fs::path(args[0]).stem().string(), args[0], args.size() == 2 ? args[1] : "",
                options.left_off, options.right_off, options.rig, json::object(), args[0]};
  frames_.push_back(std::move(in));
}

Inputs::~Inputs() = default;
Inputs::Inputs(Inputs&&) noexcept = default;

std::optional<InputFrame> Inputs::next() {
  if (!reader_) {
    if (next_ >= frames_.size()) return std::nullopt;
    return frames_[next_++];
  }
  auto rec = reader_->next();
  if (!rec) return std::nullopt;
  const std::string where =
      (reader_->name() == "<stdin>" ? std::string("stdin") : reader_->name()) + " line " + std::to_string(reader_->line_number());
  if (!rec->is_object()) throw_bad_input(where, "a record must be a JSON object");
  const PipelineRecord pr{*rec};
  if (options_.need_left && pr.str("left").empty()) throw_bad_input(where, "record has no \"left\" image path");
  if (options_.need_right && pr.str("right").empty()) throw_bad_input(where, "record has no \"right\" image path");
  InputFrame in;
  in.index = index_++;
  in.left = pr.str("left");
  in.right = pr.str("right");
  in.left_off = pr.str("left_off");
  in.right_off = pr.str("right_off");
  in.rig = rig_for(options_.rig, pr.str("rig"));
  in.name = pr.str("frame").empty() ? fallback_name(in.left, in.index) : pr.str("frame");
  in.record = std::move(*rec);
  in.where = where;
  return in;
}

Inputs open_inputs(const std::vector<std::string>& args, const InputOptions& options) { return Inputs(args, options); }

const Rig& RigCache::get(const fs::path& path) {
  auto it = rigs_.find(path.string());
  if (it == rigs_.end()) it = rigs_.emplace(path.string(), load_rig(path)).first;
  return it->second;
}

}  // namespace binocle
