#pragma once
#include <functional>
#include <limits>
#include <string>
#include <vector>

namespace hddnet {

std::string Trim(const std::string& s);
std::vector<std::string> Split(const std::string& s, char sep);
bool EndsWithCaseInsensitive(const std::string& s, const std::string& suffix);
std::string ToLower(std::string s);

// Parses "1.0, 2,3" into doubles; throws Error mentioning `what` on bad input.
std::vector<double> ParseDoubleList(const std::string& s, const std::string& what);
std::vector<int> ParseIntList(const std::string& s, const std::string& what);

// Worker threads for `requested` (-1 or 0 = all cores), at most max_useful (>= 1).
int ResolveNumThreads(int requested, int max_useful = std::numeric_limits<int>::max());

// The shortest decimal text that reads back as exactly `v` (at most 17 significant digits):
// files we write round-trip without "1520.4000000000001".
std::string FormatDouble(double v);

// Reads a whole file (binary); throws Error naming the file.
std::string ReadFileToString(const std::string& path);
// Calls fn(line, line_number) for each line of a text file that is neither blank nor a
// '#' comment, trimmed, with its 1-based number (for errors naming file and line).
void ForEachDataLine(const std::string& path,
                     const std::function<void(const std::string& line, int line_number)>& fn);
// Writes atomically: to a temporary beside it, then rename, so a crash never leaves
// half a file.
void WriteFileAtomic(const std::string& path, const std::string& content);

// A scratch folder, <temp>/hddnet_<what>_<pid>, created now and removed with everything in
// it when the object goes (also when an error unwinds past it).
class ScratchFolder {
 public:
  explicit ScratchFolder(const std::string& what);
  ~ScratchFolder();
  ScratchFolder(const ScratchFolder&) = delete;
  ScratchFolder& operator=(const ScratchFolder&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// The value of option `name` ("--name value" or "--name=value") in a command line, or
// `fallback` when absent (the last occurrence wins, as in Boost.Program_options). For
// options that set other options' defaults, e.g. a preset, before the full parse.
std::string FindOptionValue(int argc, char** argv, const std::string& name,
                            const std::string& fallback);

// Finds a default model file by name: the build tree's models/, then the install tree's.
// Returns "" when neither has it.
std::string FindDefaultModelFile(const std::string& file_name);

}  // namespace hddnet
