#pragma once
// Running external programs (colmap, gnuplot) without a shell.
#include <string>
#include <vector>

namespace hddnet {

// Runs args[0] (looked up in PATH) with args[1..], stdin from /dev/null, stdout and
// stderr to log_path. Returns the exit status, 128 + signal when killed. Throws
// Error when the program cannot be started.
int RunProgram(const std::vector<std::string>& args, const std::string& log_path);

// The last max_chars characters of a log file, for error messages.
std::string LogTail(const std::string& path, size_t max_chars = 2000);

}  // namespace hddnet
