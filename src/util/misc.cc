#include "util/misc.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <charconv>
#include <fstream>
#include <limits>
#include <sstream>
#include <atomic>
#include <thread>
#include <unistd.h>

#include "util/error.h"

namespace hddnet {

std::string Trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

int ResolveNumThreads(int requested, int max_useful) {
  int n = requested;
  if (n <= 0) n = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return std::max(1, std::min(n, max_useful));
}

std::string FormatDouble(double v) {
  char buf[64];  // std::to_chars' shortest form: fixed or scientific, whichever is shorter
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  std::istringstream is(s);
  while (std::getline(is, cur, sep)) out.push_back(cur);
  if (!s.empty() && s.back() == sep) out.emplace_back();
  return out;
}

std::string ToLower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

bool EndsWithCaseInsensitive(const std::string& s, const std::string& suffix) {
  if (suffix.size() > s.size()) return false;
  return ToLower(s.substr(s.size() - suffix.size())) == ToLower(suffix);
}

std::vector<double> ParseDoubleList(const std::string& s, const std::string& what) {
  std::vector<double> out;
  if (Trim(s).empty()) return out;
  for (const auto& part : Split(s, ',')) {
    const std::string t = Trim(part);
    char* end = nullptr;
    const double v = std::strtod(t.c_str(), &end);
    HDDNET_CHECK(!t.empty() && end && *end == '\0', what, ": '", t, "' is not a number (in '", s,
                 "')");
    out.push_back(v);
  }
  return out;
}

std::vector<int> ParseIntList(const std::string& s, const std::string& what) {
  std::vector<int> out;
  for (double v : ParseDoubleList(s, what)) {
    // Range first: casting a double outside int's range (or NaN) is undefined behaviour.
    HDDNET_CHECK(std::isfinite(v) && v >= std::numeric_limits<int>::min() &&
                     v <= std::numeric_limits<int>::max() && v == std::trunc(v),
                 what, ": '", v, "' is not an integer in int's range");
    out.push_back(static_cast<int>(v));
  }
  return out;
}

std::string ReadFileToString(const std::string& path) {
  // An ifstream opens a directory without complaint and reads it as empty.
  std::error_code ec;
  HDDNET_CHECK(!std::filesystem::is_directory(path, ec), "'", path,
               "' is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  HDDNET_CHECK(in, "cannot open file '", path, "'");
  std::ostringstream os;
  os << in.rdbuf();
  HDDNET_CHECK(!in.bad(), "error reading file '", path, "'");
  return os.str();
}

void ForEachDataLine(const std::string& path,
                     const std::function<void(const std::string& line, int line_number)>& fn) {
  std::istringstream in(ReadFileToString(path));
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    line = Trim(line);
    if (!line.empty() && line[0] != '#') fn(line, line_number);
  }
}

ScratchFolder::ScratchFolder(const std::string& what)
    : path_((std::filesystem::temp_directory_path() /
             ("hddnet_" + what + "_" + std::to_string(::getpid())))
                .string()) {
  std::filesystem::create_directories(path_);
}

ScratchFolder::~ScratchFolder() {
  std::error_code ec;  // never throw from a destructor; a leftover folder is harmless
  std::filesystem::remove_all(path_, ec);
}

void WriteFileAtomic(const std::string& path, const std::string& content) {
  // A temporary name unique to this process and call: concurrent writers of the same
  // file (parallel test processes, two runs) never share a temporary.
  static std::atomic<unsigned> counter{0};
  const std::string tmp =
      path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    HDDNET_CHECK(out, "cannot write file '", tmp, "'");
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.flush();
    HDDNET_CHECK(out, "error writing file '", tmp, "' (disk full?)");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  HDDNET_CHECK(!ec, "cannot rename '", tmp, "' to '", path, "': ", ec.message());
}

std::string FindDefaultModelFile(const std::string& file_name) {
  namespace fs = std::filesystem;
  if (const char* env = std::getenv("HDDNET_MODEL_DIR")) {
    const fs::path p = fs::path(env) / file_name;
    if (fs::exists(p)) return p.string();
  }
  for (const char* dir : {HDDNET_BUILD_MODEL_DIR, HDDNET_INSTALL_MODEL_DIR}) {
    const fs::path p = fs::path(dir) / file_name;
    if (fs::exists(p)) return p.string();
  }
  return "";
}

std::string FindOptionValue(int argc, char** argv, const std::string& name,
                            const std::string& fallback) {
  std::string value = fallback;
  const std::string flag = "--" + name;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == flag && i + 1 < argc) {
      value = argv[++i];
    } else if (arg.rfind(flag + "=", 0) == 0) {
      value = arg.substr(flag.size() + 1);
    }
  }
  return value;
}

}  // namespace hddnet
