#include "binocle/input_path.hpp"

#include <system_error>

#include "binocle/error.hpp"

namespace binocle {

PathKind input_path_kind(const std::filesystem::path& path) {
  std::error_code ec;
  const std::filesystem::file_status st = std::filesystem::status(path, ec);
  if (st.type() == std::filesystem::file_type::not_found) return PathKind::missing;  // ENOENT, ENOTDIR
  if (ec) throw_bad_input(path.string(), "cannot be looked up: " + ec.message());
  return std::filesystem::is_directory(st) ? PathKind::directory : PathKind::other;
}

void require_input_file(const std::filesystem::path& path, const std::string& what) {
  switch (input_path_kind(path)) {
    case PathKind::missing: throw_bad_input(path.string(), "no such file");
    case PathKind::directory: throw_bad_input(path.string(), "is a directory, not " + what);
    case PathKind::other: return;
  }
}

}  // namespace binocle
