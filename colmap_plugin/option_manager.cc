#include "colmap_plugin/option_manager.h"

#include <iostream>

namespace po = boost::program_options;

namespace hddnet {

OptionManager::OptionManager(const std::string& command)
    : command_(command), desc_("Options of 'hddnet_colmap " + command + "'") {
  desc_.add_options()("help,h", "print the options with their defaults");
}

void OptionManager::AddBool(const std::string& name, bool* value, const std::string& help) {
  // COLMAP spells booleans 0/1; "true"/"false" are accepted too.
  desc_.add_options()(name.c_str(),
                      po::value<std::string>()->default_value(*value ? "1" : "0")->notifier(
                          [value, name](const std::string& s) {
                            if (s == "1" || s == "true") {
                              *value = true;
                            } else if (s == "0" || s == "false") {
                              *value = false;
                            } else {
                              throw po::error("--" + name + " expects 0 or 1, got '" + s + "'");
                            }
                          }),
                      help.c_str());
}

void OptionManager::PrintHelp() const { std::cout << desc_ << std::endl; }

bool OptionManager::Parse(int argc, char** argv, int* exit_code) {
  try {
    po::variables_map vm;
    po::store(po::parse_command_line(argc, argv, desc_), vm);
    if (vm.count("help")) {
      PrintHelp();
      *exit_code = 0;
      return false;
    }
    po::notify(vm);
  } catch (const std::exception& e) {
    std::cerr << "ERROR: " << command_ << ": " << e.what() << "\n"
              << "(run 'hddnet_colmap " << command_ << " -h' for the options)\n";
    *exit_code = 2;
    return false;
  }
  return true;
}

}  // namespace hddnet
