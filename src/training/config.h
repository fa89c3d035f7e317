#pragma once
// The training configuration file: a flat TOML subset parsed in-house.
//
//   # comment
//   [section]
//   key = 8                 # numbers
//   name = "text"           # strings (quotes optional for a single word)
//   flag = true             # booleans
//   windows = [8, 16, 24]   # flat arrays of numbers
//
// Keys are addressed as "section.key"; every key can also be set on the command line
// as --section.key=value. Options structs bind their fields to keys once (ConfigBinder),
// so the file, the CLI, the resolved config and the code never disagree.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace hddnet::training {

class Config {
 public:
  // Throws Error naming `source` and the line for malformed input.
  static Config Parse(const std::string& text, const std::string& source = "<config>");
  static Config FromFile(const std::string& path);

  // key is "section.key"; value in the file's syntax (quotes and brackets optional).
  void Set(const std::string& key, const std::string& value);
  bool Has(const std::string& key) const { return values_.count(key) > 0; }
  // The normalised value: strings unquoted, arrays as "a, b, c". Throws if missing.
  const std::string& Get(const std::string& key) const;
  const std::map<std::string, std::string>& values() const { return values_; }
  // Where each value came from ("file.toml:12", "command line"), for error messages.
  std::string Origin(const std::string& key) const;

  // Applies "--section.key=value" arguments; any other argument is an error.
  void ApplyOverrides(const std::vector<std::string>& args);

 private:
  std::map<std::string, std::string> values_;
  std::map<std::string, std::string> origins_;
};

// Reads (FromConfig) or writes (ToText) a set of bound fields. Usage:
//   void Visit(ConfigBinder& b) { b.Bind("train.batch_size", &batch_size); ... }
class ConfigBinder {
 public:
  enum class Mode { kRead, kWrite };
  // Reading: every key of `config` must be bound, or Finish() throws naming it
  // (typos never pass silently). Keys absent from the config keep the field's value.
  static ConfigBinder Reader(const Config& config);
  static ConfigBinder Writer();

  void Bind(const std::string& key, int* v);
  void Bind(const std::string& key, int64_t* v);
  void Bind(const std::string& key, uint64_t* v);
  void Bind(const std::string& key, double* v);
  void Bind(const std::string& key, bool* v);
  void Bind(const std::string& key, std::string* v);
  void Bind(const std::string& key, std::vector<int>* v);
  void Bind(const std::string& key, std::vector<double>* v);

  // Reader: throws for keys present in the config but never bound.
  void Finish() const;
  // Writer: the bound values as a config file, grouped by section in binding order.
  std::string ToText() const;

 private:
  ConfigBinder(Mode mode, const Config* config) : mode_(mode), config_(config) {}
  const std::string* Value(const std::string& key);
  void Emit(const std::string& key, const std::string& value);

  Mode mode_;
  const Config* config_;
  std::vector<std::string> bound_;
  std::vector<std::pair<std::string, std::string>> written_;
};

}  // namespace hddnet::training
