// What a path a reader was given names, without std::filesystem's throwing calls: a name the system
// cannot look up (a component longer than NAME_MAX, a loop of links, a directory we may not search)
// is bad input naming the path, like a missing file — never a filesystem_error (exit 1).
#pragma once
#include <filesystem>
#include <string>

namespace binocle {

enum class PathKind { missing, directory, other };

// Throws bad_input "<path>: cannot be looked up: <reason>" when the system cannot tell.
PathKind input_path_kind(const std::filesystem::path& path);

// Throws bad_input "<path>: no such file" or "<path>: is a directory, not <what>" unless `path`
// names something that is not a directory.
void require_input_file(const std::filesystem::path& path, const std::string& what);

}  // namespace binocle
