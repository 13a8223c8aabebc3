// The frames a tool reads (docs/formats.md "Inputs"): `LEFT [RIGHT]` images (or two directories /
// globs paired by name), a dataset directory, or JSON Lines records on a file or stdin (`-`), all
// yielded as one kind of frame with one rule for the rig: an explicit `--rig` wins over the
// record's (or the dataset's) rig.
#pragma once
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/dataset.hpp"
#include "binocle/io.hpp"
#include "binocle/rig.hpp"
#include "binocle/image_size.hpp"

namespace binocle {

struct InputFrame {
  int index = 0;                 // 0-based position in the input
  std::string name;              // the record's `frame`, else the left image's stem, else index as %06d
  fs::path left, right;          // right empty for mono (left empty only for records without one)
  fs::path left_off, right_off;  // laser-off frames; empty when there are none
  fs::path rig;                  // the rig that applies (`--rig`, else the record's / dataset's); may be empty
  json record = json::object();  // the record as read (a records line, frames.jsonl entry); {} for images
  std::string where;             // names the frame in errors: "stdin line 3", "records.jsonl line 3", a file
};

struct InputOptions {
  std::string rig;                  // explicit --rig: wins over every record's and the dataset's rig
  std::string left_off, right_off;  // explicit laser-off images of a single LEFT [RIGHT] frame
  bool need_left = true;            // a record without `left` is bad input
  bool need_right = false;          // a record without `right`, a dataset without right/: bad input
};

// The one rig precedence rule: explicit (a --rig flag) wins over the record's or dataset's rig.
std::string rig_for(const std::string& explicit_rig, const std::string& record_rig);

class Inputs {
 public:
  enum class Kind { images, image_dirs, dataset, records };
  Inputs(const std::vector<std::string>& args, const InputOptions& options);
  ~Inputs();
  Inputs(Inputs&&) noexcept;
  // The next frame, nullopt at the end. Records are read (and checked) one at a time.
  std::optional<InputFrame> next();
  Kind kind() const { return kind_; }
  // More than one frame may come (anything but LEFT [RIGHT] image files): outputs name directories.
  bool sequence() const { return kind_ != Kind::images; }
  // Frames known in advance (0 for records).
  size_t size() const { return frames_.size(); }
  const std::optional<Dataset>& dataset() const { return dataset_; }
  const InputOptions& options() const { return options_; }

 private:
  Kind kind_ = Kind::images;
  InputOptions options_;
  std::vector<InputFrame> frames_;
  size_t next_ = 0;
  int index_ = 0;
  std::unique_ptr<JsonLinesReader> reader_;
  std::optional<Dataset> dataset_;
};

// args: {LEFT}, {LEFT, RIGHT} (files, or directories / globs paired by name), {DATASET_DIR},
// {"-"} or {RECORDS.jsonl}. Bad input (a missing dataset, unpaired names) throws before any frame.
Inputs open_inputs(const std::vector<std::string>& args, const InputOptions& options = {});

// check_size, the one form of every size-mismatch message: binocle/image_size.hpp (included above).

// Rigs loaded once per path.
class RigCache {
 public:
  const Rig& get(const fs::path& path);
  const Rig* find(const fs::path& path) { return path.empty() ? nullptr : &get(path); }

 private:
  std::map<std::string, Rig> rigs_;
};

}  // namespace binocle
