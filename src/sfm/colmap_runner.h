#pragma once
// Runs the stock `colmap` executable as a subprocess (the Debian package ships no
// library): arguments are passed verbatim (no shell), stdout and stderr go to a log file,
// and a failure is reported with the exact command line and the end of the log.
#include <string>
#include <vector>

namespace hddnet {

// The colmap executable to use: `configured` when non-empty, else $HDDNET_COLMAP_EXECUTABLE,
// else "colmap" (looked up on PATH).
std::string ColmapExecutable(const std::string& configured = "");

// The command as a user could paste it into a shell (arguments quoted where needed).
std::string FormatCommandLine(const std::string& executable, const std::vector<std::string>& args);

// Runs `executable args...`, appending its stdout and stderr to `log_path` (its folder is
// created). Returns the exit status (128 + signal when it was killed). Throws Error when it
// cannot be started.
int RunProcess(const std::string& executable, const std::vector<std::string>& args,
               const std::string& log_path);

// RunProcess, but a non-zero exit throws Error naming the failed command, the log file
// and its last lines.
void RunColmap(const std::string& executable, const std::vector<std::string>& args,
               const std::string& log_path);

// The last `max_lines` lines of a text file ("" when it cannot be read).
std::string TailOfFile(const std::string& path, int max_lines = 15);

}  // namespace hddnet
