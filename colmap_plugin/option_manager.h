#pragma once
// COLMAP-style command-line options: "--Section.name value", every option listed with
// its default by -h, unknown options rejected with a clear message.
#include <boost/program_options.hpp>
#include <functional>
#include <iomanip>
#include <sstream>
#include <string>
#include <vector>

#include "features/extractor.h"
#include "pairing/pairing.h"

namespace hddnet {

// Splits a command line: options starting with `prefix` (e.g. "--Mapper."), with their
// values, go to *pass_through verbatim, for the COLMAP command behind ours to check; the
// rest, argv[0] first, to *own. Options starting with one of `keep` stay in *own.
void SplitPassThroughOptions(int argc, char** argv, const std::string& prefix,
                             const std::vector<std::string>& keep,
                             std::vector<std::string>* pass_through, std::vector<char*>* own);

class OptionManager {
 public:
  // `program` names the executable in the help and in errors (hddnet_eval registers the
  // same extraction options through this class).
  explicit OptionManager(const std::string& command, const std::string& program = "hddnet_colmap");

  template <typename T>
  void Add(const std::string& name, T* value, const std::string& help) {
    // The default as a user would type it (0.8, not 0.80000000000000004).
    std::ostringstream text;
    text << std::setprecision(10) << *value;
    desc_.add_options()(name.c_str(),
                        boost::program_options::value<T>(value)->default_value(*value, text.str()),
                        help.c_str());
  }
  // Required options have no default.
  template <typename T>
  void AddRequired(const std::string& name, T* value, const std::string& help) {
    desc_.add_options()(name.c_str(), boost::program_options::value<T>(value)->required(),
                        help.c_str());
  }
  void AddBool(const std::string& name, bool* value, const std::string& help);
  // The --HDDNetExtraction.* options (as COLMAP's AddExtractionOptions), after applying
  // the --HDDNetExtraction.preset found in argv. Throws Error for an unknown preset.
  void AddExtractionOptions(int argc, char** argv, HDDNetExtractionOptions* options);

  // The --RetrievalMatching.* options (VLAD retrieval), shared by the commands that use it.
  void AddRetrievalOptions(RetrievalOptions* options);

  // Returns false when the command should exit: after -h (exit_code 0) or a parse error
  // (printed, exit_code 2).
  bool Parse(int argc, char** argv, int* exit_code);
  void PrintHelp() const;

 private:
  std::string command_, program_;
  boost::program_options::options_description desc_;
  std::string extraction_preset_;
};

// Runs a command's work: an exception is printed as "ERROR: <what>" and gives exit 1.
int ReportErrors(const std::function<int()>& run);

}  // namespace hddnet
