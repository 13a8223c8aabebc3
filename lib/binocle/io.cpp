#include "binocle/io.hpp"

#include <bit>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>

#include <algorithm>
#include <charconv>
#include <cerrno>

#include <fcntl.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <poll.h>
#include <unistd.h>
#include <turbojpeg.h>
#include <zlib.h>

#include "binocle/error.hpp"
#include "binocle/input_path.hpp"
#include "binocle/interrupt.hpp"

namespace binocle {
namespace {

fs::path temporary_beside(const fs::path& path) {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  const auto parent = path.parent_path();
  const std::string name = "." + path.stem().string() + ".tmp" + std::to_string(::getpid()) + "_" +
                           std::to_string(rng() % 1000000) + path.extension().string();
  return parent.empty() ? fs::path(name) : parent / name;
}

thread_local OutputBatch::State* active_batch = nullptr;

}  // namespace

struct OutputBatch::State {
  struct Staged {
    fs::path tmp, target, shown;  // shown: the name the user gave, for messages
  };
  std::vector<Staged> staged;
  std::vector<fs::path> created_dirs;  // outermost first
  bool committed = false;
};

OutputBatch::OutputBatch() {
  if (active_batch != nullptr) return;  // joins the outer batch
  state_ = std::make_unique<State>();
  active_batch = state_.get();
}

OutputBatch::~OutputBatch() {
  if (!state_) return;
  active_batch = nullptr;
  if (state_->committed) return;
  std::error_code ignored;
  for (const auto& s : state_->staged) fs::remove(s.tmp, ignored);
  for (auto it = state_->created_dirs.rbegin(); it != state_->created_dirs.rend(); ++it)
    fs::remove(*it, ignored);  // only if empty
}

void OutputBatch::commit() {
  if (!state_ || state_->committed) return;
  for (const auto& s : state_->staged) {
    std::error_code ec;
    fs::rename(s.tmp, s.target, ec);
    if (ec) throw_bad_input(s.shown.string(), "cannot write: " + ec.message());
  }
  state_->committed = true;
}

namespace {

void ensure_parent(const fs::path& path) {
  const auto parent = path.parent_path();
  if (!parent.empty() && !fs::exists(parent)) {
    std::vector<fs::path> missing;  // the directories this call creates, outermost first
    for (fs::path p = parent; !p.empty() && !fs::exists(p); p = p.parent_path()) missing.insert(missing.begin(), p);
    std::error_code ec;
    fs::create_directories(parent, ec);
    if (ec) throw_bad_input(parent.string(), "cannot create directory: " + ec.message());
    if (active_batch != nullptr)
      active_batch->created_dirs.insert(active_batch->created_dirs.end(), missing.begin(), missing.end());
  }
}

// Where a write to `path` lands: symlinks followed (a relative link from the link's directory).
fs::path follow_symlinks(const fs::path& path) {
  fs::path p = path;
  for (int hops = 0; hops < 40; ++hops) {
    std::error_code ec;
    if (!fs::is_symlink(fs::symlink_status(p, ec))) return p;
    const fs::path t = fs::read_symlink(p, ec);
    if (ec) return p;
    p = t.is_absolute() ? t : p.parent_path() / t;
  }
  throw_bad_input(path.string(), "too many levels of symbolic links");
}

// An existing target that is neither a regular file nor a directory (device, FIFO, socket,
// /dev/stdout): written in place, never renamed over.
bool is_special_target(const fs::path& path) {
  std::error_code ec;
  const auto st = fs::status(path, ec);
  return !ec && fs::exists(st) && !fs::is_regular_file(st) && !fs::is_directory(st);
}

[[noreturn]] void throw_stdout_failure(int err) {
  pollfd p{STDOUT_FILENO, POLLOUT, 0};
  const bool peer_closed = ::poll(&p, 1, 0) == 1 && (p.revents & POLLERR);
  if (err == EPIPE || peer_closed) throw Error(ExitCode::broken_pipe, "<stdout>: closed by its reader");
  throw_bad_input("<stdout>", std::string("write failed: ") + std::strerror(err ? err : EIO));
}

// Writes all of [data, data + n) to fd; a failure is bad_input naming `name` (EPIPE on stdout:
// broken_pipe).
void write_all(int fd, const char* data, size_t n, const std::string& name) {
  while (n > 0) {
    const ssize_t w = ::write(fd, data, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      if (errno == EPIPE) throw Error(ExitCode::broken_pipe, name + ": closed by its reader");
      throw_bad_input(name, std::string("cannot write: ") + std::strerror(errno));
    }
    data += w;
    n -= size_t(w);
  }
}

// Copies the finished temporary into a special target (a FIFO without a reader is refused
// instead of blocking).
void copy_into(const fs::path& tmp, const fs::path& target) {
  const int out = ::open(target.c_str(), O_WRONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
  if (out < 0) throw_bad_input(target.string(), std::string("cannot open for writing: ") + std::strerror(errno));
  ::fcntl(out, F_SETFL, ::fcntl(out, F_GETFL) & ~O_NONBLOCK);
  std::ifstream in(tmp, std::ios::binary);
  std::vector<char> buf(1 << 16);
  try {
    while (in) {
      in.read(buf.data(), std::streamsize(buf.size()));
      write_all(out, buf.data(), size_t(in.gcount()), target.string());
    }
  } catch (...) {
    ::close(out);
    throw;
  }
  ::close(out);
}

// read() that returns early on SIGINT/SIGTERM (Error(ExitCode::interrupted)) even when the fd
// would block: poll() waits on the fd and the interrupt pipe together.
size_t read_interruptible(int fd, char* buf, size_t n, const std::string& name) {
  for (;;) {
    throw_if_interrupted();
    const int ifd = interrupt_fd();
    if (ifd >= 0) {
      pollfd p[2] = {{fd, POLLIN, 0}, {ifd, POLLIN, 0}};
      const int r = ::poll(p, 2, -1);
      if (r < 0 && errno != EINTR) throw_bad_input(name, std::string("cannot read: ") + std::strerror(errno));
      if (r <= 0 || (p[0].revents == 0)) continue;  // EINTR or the interrupt pipe: checked above
    }
    const ssize_t got = ::read(fd, buf, n);
    if (got >= 0) return size_t(got);
    if (errno == EINTR || errno == EAGAIN) continue;
    throw_bad_input(name, std::string("cannot read: ") + std::strerror(errno));
  }
}

int open_for_reading(const fs::path& path, const std::string& what) {
  require_input_file(path, what);
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw_bad_input(path.string(), std::string("cannot open: ") + std::strerror(errno));
  return fd;
}

// Builds the value as nlohmann's DOM parser does, refusing deep nesting before it is built and
// naming the field of a number that does not fit.
class LimitedSax {
 public:
  using dom = nlohmann::detail::json_sax_dom_parser<json>;
  LimitedSax(json& root, std::string where) : dom_(root, true), where_(std::move(where)) {}

  bool null() { return dom_.null(); }
  bool boolean(bool v) { return dom_.boolean(v); }
  bool number_integer(json::number_integer_t v) { return dom_.number_integer(v); }
  bool number_unsigned(json::number_unsigned_t v) { return dom_.number_unsigned(v); }
  bool number_float(json::number_float_t v, const json::string_t& s) { return dom_.number_float(v, s); }
  bool string(json::string_t& v) { return dom_.string(v); }
  bool binary(json::binary_t& v) { return dom_.binary(v); }
  bool start_object(std::size_t n) {
    push("");
    return dom_.start_object(n);
  }
  bool key(json::string_t& k) {
    path_.back() = k;
    return dom_.key(k);
  }
  bool end_object() {
    path_.pop_back();
    return dom_.end_object();
  }
  bool start_array(std::size_t n) {
    push("[]");
    return dom_.start_array(n);
  }
  bool end_array() {
    path_.pop_back();
    return dom_.end_array();
  }
  template <class Exception>
  bool parse_error(std::size_t position, const std::string& token, const Exception& e) {
    if (e.id == 406) {  // out_of_range: number overflow
      std::string field;
      for (const auto& k : path_)
        if (!k.empty()) field += (field.empty() || k == "[]" ? "" : ".") + k;
      throw_bad_input(where_, (field.empty() ? std::string() : "field '" + field + "': ") + "number " +
                                  token.substr(0, 40) + " is out of range");
    }
    throw_bad_input(where_, "malformed JSON at byte " + std::to_string(position) + ": " + e.what());
  }

 private:
  void push(std::string k) {
    if (int(path_.size()) >= kMaxJsonDepth)
      throw_bad_input(where_, "JSON nested deeper than " + std::to_string(kMaxJsonDepth) + " levels");
    path_.push_back(std::move(k));
  }
  dom dom_;
  std::string where_;
  std::vector<std::string> path_;
};

}  // namespace

void check_image_size(long long width, long long height, const std::string& file, const std::string& what) {
  if (width <= 0 || height <= 0 || width > kMaxImageSide || height > kMaxImageSide ||
      width * height > kMaxImagePixels)
    throw_bad_input(file, what + " " + std::to_string(width) + "x" + std::to_string(height) +
                              " is outside 1.." + std::to_string(kMaxImageSide) + " px per side or over " +
                              std::to_string(kMaxImagePixels) + " px");
}

bool is_valid_utf8(std::string_view text) {
  size_t i = 0;
  while (i < text.size()) {
    const auto b0 = static_cast<unsigned char>(text[i]);
    if (b0 < 0x80) {
      ++i;
      continue;
    }
    int extra = 0;
    uint32_t cp = 0, min_cp = 0;
    if ((b0 & 0xE0) == 0xC0) extra = 1, cp = b0 & 0x1F, min_cp = 0x80;
    else if ((b0 & 0xF0) == 0xE0) extra = 2, cp = b0 & 0x0F, min_cp = 0x800;
    else if ((b0 & 0xF8) == 0xF0) extra = 3, cp = b0 & 0x07, min_cp = 0x10000;
    else return false;
    if (i + size_t(extra) >= text.size()) return false;
    for (int k = 1; k <= extra; ++k) {
      const auto b = static_cast<unsigned char>(text[i + size_t(k)]);
      if ((b & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (b & 0x3F);
    }
    if (cp < min_cp || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += size_t(extra) + 1;
  }
  return true;
}

json parse_json(std::string_view text, const std::string& where) {
  json root;
  LimitedSax sax(root, where);
  json::sax_parse(text, &sax);
  return root;
}

fs::path file_in_dir(const std::string& dir, const std::string& name, const std::string& suffix,
                     const std::string& what) {
  const bool plain = !name.empty() && name != "." && name != ".." &&
                     std::none_of(name.begin(), name.end(), [](char c) {
                       return c == '/' || c == '\\' || (static_cast<unsigned char>(c) < 0x20) || c == 0x7f;
                     });
  if (!plain)
    throw_bad_input(what, "frame name '" + name.substr(0, 80) +
                              "' is not a plain file name (no '/', '\\', '..' or control bytes)");
  return fs::path(dir) / (name + suffix);
}

void write_stdout(const std::string& text) {
  errno = 0;
  std::cout.write(text.data(), std::streamsize(text.size()));
  std::cout.flush();
  if (!std::cout) throw_stdout_failure(errno);
}

void check_stdout() {
  errno = 0;
  std::cout.flush();
  if (!std::cout) throw_stdout_failure(errno);
}

namespace {

// Runs `steps`, then removes the temporary whatever happened (after a rename it is already
// gone); an encoder's cv::Exception becomes bad input naming `path`.
void using_temporary(const fs::path& tmp, const fs::path& path, const std::function<void()>& steps) {
  struct Remove {
    const fs::path& p;
    ~Remove() {
      std::error_code ignored;
      fs::remove(p, ignored);
    }
  } remove{tmp};
  try {
    steps();
  } catch (const cv::Exception& e) {
    throw_bad_input(path.string(), std::string("cannot write: ") + e.err);
  }
}

}  // namespace

void write_atomically(const fs::path& path, const std::function<void(const fs::path& tmp)>& write) {
  if (is_special_target(path)) {
    // Encoded in the temp directory, then copied into the device or FIFO; a name without an
    // extension (/dev/null) is given .png, so an image writer finds a codec.
    fs::path name = path.filename();
    if (!name.has_extension()) name += ".png";
    const fs::path tmp = temporary_beside(fs::temp_directory_path() / name);
    using_temporary(tmp, path, [&] {
      write(tmp);
      copy_into(tmp, path);
    });
    return;
  }
  const fs::path target = follow_symlinks(path);
  if (fs::is_directory(target)) throw_bad_input(path.string(), "is a directory (a file name is needed)");
  ensure_parent(target);
  const fs::path tmp = temporary_beside(target);
  {  // an unwritable directory is one clear line, before any encoder runs
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0) {
      const auto dir = target.parent_path().empty() ? fs::path(".") : target.parent_path();
      throw_bad_input(path.string(), "cannot write in " + dir.string() + ": " + std::strerror(errno));
    }
    ::close(fd);
  }
  if (active_batch != nullptr) {  // renamed at the batch's commit, removed by the batch otherwise
    active_batch->staged.push_back({tmp, target, path});
    try {
      write(tmp);
    } catch (const cv::Exception& e) {
      throw_bad_input(path.string(), std::string("cannot write: ") + e.err);
    }
    return;
  }
  using_temporary(tmp, path, [&] {
    write(tmp);
    std::error_code ec;
    fs::rename(tmp, target, ec);
    if (ec) throw_bad_input(path.string(), "cannot write: " + ec.message());
  });
}

void write_text_atomically(const fs::path& path, const std::string& text) {
  write_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    out << text;
    out.flush();
    if (!out) throw_bad_input(path.string(), "cannot write file");
  });
}

namespace {

// libjpeg decodes a cut-off JPEG with a warning and grey rows; a complete one has an end-of-image
// marker after its last start-of-scan (neither can occur inside entropy-coded data).
bool is_truncated_jpeg(std::string_view bytes) {
  const size_t sos = bytes.rfind("\xFF\xDA");
  const size_t eoi = bytes.rfind("\xFF\xD9");
  return sos == std::string_view::npos || eoi == std::string_view::npos || eoi < sos;
}

std::string printable(std::string s) {
  for (char& c : s)
    if (c < 0x20 || c > 0x7E) c = '?';
  return s;
}

// Image files are read whole before they are decoded; a device or a pipe that never ends
// (`/dev/zero`) is refused here instead of filling the memory.
constexpr size_t kMaxImageFileBytes = size_t(1) << 30;

std::string read_file_bytes(const fs::path& path, size_t max_bytes) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw_bad_input(path.string(), std::string("cannot open: ") + std::strerror(errno));
  std::string bytes;
  char chunk[1 << 16];
  while (in.read(chunk, sizeof chunk) || in.gcount() > 0) {
    bytes.append(chunk, size_t(in.gcount()));
    if (bytes.size() > max_bytes)
      throw_bad_input(path.string(), "more than " + std::to_string(max_bytes >> 20) + " MiB: not an image file");
  }
  if (in.bad()) throw_bad_input(path.string(), "read error");
  return bytes;
}

// The image formats read_image decodes, by their first bytes. OpenCV's imdecode would also hand
// anything else to every decoder it was built with (GDCM's DICOM reader allocated gigabytes for a
// 144-byte file), so other bytes are refused before it sees them.
const char* image_format(std::string_view b) {
  auto starts = [&](std::string_view magic) { return b.substr(0, magic.size()) == magic; };
  if (starts("\x89PNG\r\n\x1A\n")) return "PNG";
  if (starts("\xFF\xD8\xFF")) return "JPEG";
  if (starts("BM")) return "BMP";
  if (starts(std::string_view("II*\0", 4)) || starts(std::string_view("MM\0*", 4))) return "TIFF";
  if (b.size() >= 3 && b[0] == 'P' && b[1] >= '1' && b[1] <= '6' && std::isspace(static_cast<unsigned char>(b[2])))
    return "PNM";
  if (b.size() >= 12 && starts("RIFF") && b.substr(8, 4) == "WEBP") return "WebP";
  return nullptr;
}

// BMP and PNM declare their size in a header OpenCV trusts before it reads the pixels.
void check_declared_image_size(std::string_view b, std::string_view format, const std::string& file) {
  if (format == "BMP" && b.size() >= 26) {
    auto le32 = [&](size_t at) {
      return int32_t(uint32_t(uint8_t(b[at])) | uint32_t(uint8_t(b[at + 1])) << 8 | uint32_t(uint8_t(b[at + 2])) << 16 |
                     uint32_t(uint8_t(b[at + 3])) << 24);
    };
    const long long w = le32(18), h = le32(22);
    check_image_size(w, h < 0 ? -h : h, file, "BMP header declares");
  } else if (format == "PNM") {
    // "P5 <w> <h> ...": whitespace and '#' comment lines between the fields.
    long long dims[2] = {0, 0};
    size_t i = 2;
    for (long long& d : dims) {
      for (;;) {
        while (i < b.size() && std::isspace(static_cast<unsigned char>(b[i]))) ++i;
        if (i < b.size() && b[i] == '#') {
          while (i < b.size() && b[i] != '\n') ++i;
          continue;
        }
        break;
      }
      if (i >= b.size() || !std::isdigit(static_cast<unsigned char>(b[i]))) throw_bad_input(file, "malformed PNM header");
      while (i < b.size() && std::isdigit(static_cast<unsigned char>(b[i])) && d <= kMaxImageSide)
        d = d * 10 + (b[i++] - '0');
    }
    check_image_size(dims[0], dims[1], file, "PNM header declares");
  }
}

// libjpeg decodes damaged entropy-coded data with a "Corrupt JPEG data: ..." line of its own on
// stderr and garbage pixels. TurboJPEG reports those warnings instead of printing them: the whole
// scan is entropy-decoded at 1/8 scale (IDCT all but skipped) to find them before OpenCV decodes.
void check_jpeg_data(std::string_view bytes, const std::string& file) {
  tjhandle tj = tjInitDecompress();
  if (!tj) return;  // no checker: the decoder alone decides
  struct Destroy {
    tjhandle h;
    ~Destroy() { tjDestroy(h); }
  } destroy{tj};
  const auto* data = reinterpret_cast<const unsigned char*>(bytes.data());
  const auto size = static_cast<unsigned long>(bytes.size());
  int width = 0, height = 0, subsampling = 0, colorspace = 0;
  if (tjDecompressHeader3(tj, data, size, &width, &height, &subsampling, &colorspace) != 0)
    throw_bad_input(file, std::string("not a decodable JPEG: ") + tjGetErrorStr2(tj));
  check_image_size(width, height, file, "JPEG header declares");
  const tjscalingfactor eighth{1, 8};
  const int w = TJSCALED(width, eighth), h = TJSCALED(height, eighth);
  const bool cmyk = colorspace == TJCS_CMYK || colorspace == TJCS_YCCK;
  std::vector<unsigned char> small(size_t(w) * size_t(h) * (cmyk ? 4 : 1));
  if (tjDecompress2(tj, data, size, small.data(), w, 0, h, cmyk ? TJPF_CMYK : TJPF_GRAY, TJFLAG_STOPONWARNING) != 0)
    throw_bad_input(file, std::string("corrupt JPEG: ") + tjGetErrorStr2(tj));
}

uint32_t big_endian32(std::string_view b, size_t at) {
  return uint32_t(uint8_t(b[at])) << 24 | uint32_t(uint8_t(b[at + 1])) << 16 | uint32_t(uint8_t(b[at + 2])) << 8 |
         uint32_t(uint8_t(b[at + 3]));
}

// Walks a PNG's chunks (length, type, data, CRC-32) to IEND before libpng sees it, so a cut-off or
// damaged file is one line naming the byte offset instead of libpng's own stderr message.
void check_png_chunks(std::string_view bytes, const std::string& file) {
  size_t at = 8;
  bool header = false;
  while (true) {
    if (at + 12 > bytes.size())
      throw_bad_input(file, "truncated PNG at byte " + std::to_string(bytes.size()) + " (expected a chunk header at " +
                                std::to_string(at) + ")");
    const uint32_t length = big_endian32(bytes, at);
    const std::string type(bytes.substr(at + 4, 4));
    if (length > 0x7FFFFFFFu || at + 12 + length > bytes.size())
      throw_bad_input(file, "truncated PNG: chunk '" + printable(type) + "' at byte " + std::to_string(at) +
                                " declares " + std::to_string(length) + " bytes, the file has " +
                                std::to_string(bytes.size() - std::min(bytes.size(), at + 12)) + " left");
    const auto* data = reinterpret_cast<const Bytef*>(bytes.data() + at + 4);
    if (uint32_t(crc32(0L, data, uInt(length) + 4)) != big_endian32(bytes, at + 8 + length))
      throw_bad_input(file, "damaged PNG: CRC mismatch in chunk '" + printable(type) + "' at byte " + std::to_string(at));
    if (!header) {
      if (type != "IHDR" || length != 13) throw_bad_input(file, "not a PNG: the first chunk is not IHDR");
      check_image_size(big_endian32(bytes, at + 8), big_endian32(bytes, at + 12), file, "PNG header declares");
      header = true;
    }
    if (type == "IEND") return;
    at += 12 + length;
  }
}

}  // namespace

void check_image_output(const std::string& path, const std::string& option) {
  if (path.empty()) return;
  const std::string ext = fs::path(path).extension().string();
  bool writable = false;
  try {
    writable = !ext.empty() && cv::haveImageWriter(path);
  } catch (const cv::Exception&) {
  }
  if (!writable)
    throw Error(ExitCode::usage, option + " " + path + ": no image format for '" + ext + "' (use .png)");
}

cv::Mat read_image(const fs::path& path, int imread_flags) {
  require_input_file(path, "an image");
  const std::string file = path.string();
  const std::string bytes = read_file_bytes(path, kMaxImageFileBytes);
  const char* format = image_format(bytes);
  if (!format)
    throw_bad_input(file, bytes.empty() ? "empty file (expected an image)"
                                        : "not an image Binocle reads (PNG, JPEG, BMP, TIFF, PNM, WebP)");
  const std::string_view kind = format;
  check_declared_image_size(bytes, kind, file);
  if (kind == "JPEG") {
    if (is_truncated_jpeg(bytes)) throw_bad_input(file, "truncated JPEG (no end-of-image marker after its data)");
    check_jpeg_data(bytes, file);
  }
  if (kind == "PNG") check_png_chunks(bytes, file);
  cv::Mat image;
  try {
    const cv::Mat buffer(1, int(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
    image = cv::imdecode(buffer, imread_flags);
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
  long long width = 0, height = 0;
  double scale = 0;
  in >> width >> height >> scale;
  if (!in || scale == 0 || !std::isfinite(scale)) throw_bad_input(name, "malformed PFM header");
  check_image_size(width, height, name, "PFM header declares");
  in.get();  // the single whitespace after the scale
  const int channels = magic == "PF" ? 3 : 1;
  const size_t row_bytes = size_t(width) * channels * sizeof(float);
  // A seekable stream must hold the declared data before it is allocated.
  const std::streampos here = in.tellg();
  if (here >= 0 && in.seekg(0, std::ios::end)) {
    const std::streamoff left = in.tellg() - here;
    in.seekg(here);
    if (left < std::streamoff(row_bytes * size_t(height)))
      throw_bad_input(name, "truncated PFM data (header declares " + std::to_string(width) + "x" +
                                std::to_string(height) + ", " + std::to_string(left) + " bytes follow)");
  }
  in.clear();
  cv::Mat image(int(height), int(width), CV_MAKETYPE(CV_32F, channels));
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
  require_input_file(path, "a PFM file");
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

std::string read_text_file(const fs::path& path) {
  std::error_code ec;
  const PathKind kind = input_path_kind(path);
  if (!fs::is_regular_file(path, ec)) throw_bad_input(path.string(), kind != PathKind::missing ? "not a file" : "no such file");
  std::ifstream in(path, std::ios::binary);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad() || !in.is_open()) throw_bad_input(path.string(), "cannot read file");
  return text;
}

PointCloud read_ply(const fs::path& path) {
  if (input_path_kind(path) == PathKind::missing) throw_bad_input(path.string(), "no such file");
  std::ifstream in(path, std::ios::binary);
  std::string line;
  std::getline(in, line);
  if (line != "ply") throw_bad_input(path.string(), "not a PLY file");
  size_t count = 0;
  bool colored = false, binary = false, header_done = false;
  int float_props = 0;
  while (std::getline(in, line)) {
    if (line.rfind("format binary_little_endian", 0) == 0) binary = true;
    else if (line.rfind("element vertex ", 0) == 0) {
      const std::string n = line.substr(15);
      const auto [end, ec] = std::from_chars(n.data(), n.data() + n.size(), count);
      if (ec != std::errc() || end != n.data() + n.size())
        throw_bad_input(path.string(), "PLY header: vertex count '" + printable(n.substr(0, 40)) + "' is not a number");
    }
    else if (line.rfind("property float ", 0) == 0) ++float_props;
    else if (line.rfind("property uchar ", 0) == 0) colored = true;
    else if (line == "end_header") { header_done = true; break; }
  }
  if (!header_done || !binary || float_props != 3)
    throw_bad_input(path.string(), "unsupported PLY (expected binary_little_endian xyz[rgb] as written by binocle)");
  const auto header_end = in.tellg();
  const uintmax_t data_bytes = header_end < 0 ? 0 : fs::file_size(path) - uintmax_t(header_end);
  const uintmax_t record_bytes = sizeof(float) * 3 + (colored ? 3 : 0);
  if (count > data_bytes / record_bytes)
    throw_bad_input(path.string(), "truncated PLY data (the header declares " + std::to_string(count) +
                                       " vertices, the file holds " + std::to_string(data_bytes / record_bytes) + ")");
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
  const bool is_stdin = path == "-";
  const std::string name = is_stdin ? "<stdin>" : path.string();
  const int fd = is_stdin ? STDIN_FILENO : open_for_reading(path, "a JSON file");
  std::string text;
  try {
    char buf[1 << 16];
    while (const size_t n = read_interruptible(fd, buf, sizeof buf, name)) text.append(buf, n);
  } catch (...) {
    if (!is_stdin) ::close(fd);
    throw;
  }
  if (!is_stdin) ::close(fd);
  return parse_json(text, name);
}

void write_json(const fs::path& path, const json& value, int indent) {
  if (path == "-") {
    write_stdout(value.dump(indent) + "\n");
    return;
  }
  write_text_atomically(path, value.dump(indent) + "\n");
}

JsonLinesReader::JsonLinesReader(const std::string& path) : name_(path == "-" ? "<stdin>" : path) {
  if (path == "-") {
    fd_ = STDIN_FILENO;
  } else {
    fd_ = open_for_reading(path, "a JSON Lines file");
    owns_fd_ = true;
  }
}

JsonLinesReader::~JsonLinesReader() {
  if (owns_fd_) ::close(fd_);
}

std::optional<json> JsonLinesReader::next() {
  for (;;) {
    const size_t nl = buffer_.find('\n', start_);
    if (nl == std::string::npos && !eof_) {
      buffer_.erase(0, start_);
      start_ = 0;
      char buf[1 << 16];
      const size_t n = read_interruptible(fd_, buf, sizeof buf, name_);
      if (n == 0) eof_ = true;
      buffer_.append(buf, n);
      continue;
    }
    if (nl == std::string::npos && start_ >= buffer_.size()) return std::nullopt;
    const size_t end = nl == std::string::npos ? buffer_.size() : nl;
    const std::string_view line(buffer_.data() + start_, end - start_);
    start_ = nl == std::string::npos ? buffer_.size() : nl + 1;
    ++line_;
    if (line.find_first_not_of(" \t\r") == std::string_view::npos) continue;
    return parse_json(line, name_ + ": line " + std::to_string(line_));
  }
}

JsonLinesWriter::JsonLinesWriter(const std::string& path) {
  if (path == "-") {  // through write_stdout
    to_stdout_ = true;
    return;
  }
  if (is_special_target(path)) {
    target_ = path;
    in_place_ = true;
    owned_ = std::make_unique<std::ofstream>(target_, std::ios::binary);
  } else {
    target_ = follow_symlinks(path);
    if (fs::is_directory(target_)) throw_bad_input(path, "is a directory (a file name is needed)");
    ensure_parent(target_);
    tmp_ = temporary_beside(target_);
    owned_ = std::make_unique<std::ofstream>(tmp_, std::ios::binary);
  }
  if (!*owned_) {
    const int err = errno;
    owned_.reset();
    throw_bad_input(path, std::string("cannot write: ") + std::strerror(err ? err : EIO));
  }
  out_ = owned_.get();
}

JsonLinesWriter::~JsonLinesWriter() {
  if (owned_ && !in_place_) {
    owned_.reset();
    std::error_code ignored;
    fs::remove(tmp_, ignored);
  }
}

void JsonLinesWriter::write(const json& record) {
  if (to_stdout_) {
    write_stdout(record.dump() + '\n');
    return;
  }
  if (!out_) throw Error(ExitCode::internal, target_.string() + ": written after close()");
  (*out_) << record.dump() << '\n';
  out_->flush();
  if (!*out_) throw_bad_input(target_.string(), "write failed");
}

void JsonLinesWriter::close() {
  if (!owned_) return;
  owned_->flush();
  const bool ok = bool(*owned_);
  owned_.reset();
  out_ = nullptr;
  if (in_place_) {
    if (!ok) throw_bad_input(target_.string(), "write failed");
    return;
  }
  std::error_code ec;
  if (interrupted() && !keep_when_interrupted_) {
    fs::remove(tmp_, ec);
    throw Error(ExitCode::interrupted, "interrupted; " + target_.string() + " not written");
  }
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

cv::Mat to_grey(const cv::Mat& image) {
  if (image.channels() != 3 && image.channels() != 4) return image;
  cv::Mat g;
  cv::cvtColor(image, g, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return g;
}

}  // namespace binocle
