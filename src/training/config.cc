#include "training/config.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <limits>
#include <sstream>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet::training {
namespace {

bool ValidName(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-')) return false;
  return true;
}

// Strips a trailing comment that is not inside a quoted string.
std::string StripComment(const std::string& line) {
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    if (line[i] == '"') quoted = !quoted;
    if (line[i] == '#' && !quoted) return line.substr(0, i);
  }
  return line;
}

// The value in normalised form; throws a bare message (the caller adds the location).
std::string NormalizeValue(const std::string& raw) {
  const std::string v = Trim(raw);
  if (v.empty()) return "";
  if (v.front() == '"') {
    HDDNET_CHECK(v.size() >= 2 && v.back() == '"', "unterminated string ", v);
    const std::string inner = v.substr(1, v.size() - 2);
    HDDNET_CHECK(inner.find('"') == std::string::npos, "quotes inside a string are not supported: ",
                 v);
    return inner;
  }
  if (v.front() == '[') {
    HDDNET_CHECK(v.back() == ']', "unterminated array ", v);
    const std::string inner = Trim(v.substr(1, v.size() - 2));
    if (inner.empty()) return "";
    std::string out;
    for (const auto& part : Split(inner, ',')) {
      const std::string t = Trim(part);
      if (t.empty()) continue;  // a trailing comma is allowed, as in TOML
      HDDNET_CHECK(t.front() != '[' && t.front() != '"', "only flat arrays of numbers are supported: ",
                   v);
      out += (out.empty() ? "" : ", ") + t;
    }
    return out;
  }
  return v;
}

std::string Where(const Config& c, const std::string& key) {
  return Msg(key, " (", c.Origin(key), ")");
}

}  // namespace

Config Config::Parse(const std::string& text, const std::string& source) {
  Config c;
  std::string section;
  std::istringstream in(text);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const std::string t = Trim(StripComment(line));
    if (t.empty()) continue;
    const std::string where = Msg(source, ":", n);
    if (t.front() == '[') {
      HDDNET_CHECK(t.back() == ']', where, ": malformed section header '", t, "'");
      section = Trim(t.substr(1, t.size() - 2));
      HDDNET_CHECK(ValidName(section), where, ": bad section name '", section,
                   "' (nested tables are not supported)");
      continue;
    }
    const size_t eq = t.find('=');
    HDDNET_CHECK(eq != std::string::npos, where, ": expected 'key = value', got '", t, "'");
    const std::string key = Trim(t.substr(0, eq));
    HDDNET_CHECK(ValidName(key), where, ": bad key '", key, "'");
    HDDNET_CHECK(!section.empty(), where, ": key '", key, "' is outside any [section]");
    const std::string full = section + "." + key;
    HDDNET_CHECK(!c.Has(full), where, ": key '", full, "' is set twice");
    try {
      c.values_[full] = NormalizeValue(t.substr(eq + 1));
    } catch (const Error& e) {
      throw Error(Msg(where, ": ", e.what()));
    }
    c.origins_[full] = where;
  }
  return c;
}

Config Config::FromFile(const std::string& path) { return Parse(ReadFileToString(path), path); }

void Config::Set(const std::string& key, const std::string& value) {
  const size_t dot = key.find('.');
  HDDNET_CHECK(dot != std::string::npos && ValidName(key.substr(0, dot)) &&
                   ValidName(key.substr(dot + 1)),
               "config key '", key, "' must be of the form section.key");
  try {
    values_[key] = NormalizeValue(value);
  } catch (const Error& e) {
    throw Error(Msg("config key '", key, "': ", e.what()));
  }
  origins_[key] = "set in code";
}

const std::string& Config::Get(const std::string& key) const {
  const auto it = values_.find(key);
  HDDNET_CHECK(it != values_.end(), "config key '", key, "' is not set");
  return it->second;
}

std::string Config::Origin(const std::string& key) const {
  const auto it = origins_.find(key);
  return it == origins_.end() ? "default" : it->second;
}

void Config::ApplyOverrides(const std::vector<std::string>& args) {
  for (const auto& arg : args) {
    HDDNET_CHECK(arg.rfind("--", 0) == 0 && arg.find('=') != std::string::npos,
                 "expected --section.key=value, got '", arg, "'");
    const size_t eq = arg.find('=');
    const std::string key = arg.substr(2, eq - 2);
    Set(key, arg.substr(eq + 1));
    origins_[key] = "command line";
  }
}

// ---------------------------------------------------------------------------

ConfigBinder ConfigBinder::Reader(const Config& config) { return ConfigBinder(Mode::kRead, &config); }
ConfigBinder ConfigBinder::Writer() { return ConfigBinder(Mode::kWrite, nullptr); }

const std::string* ConfigBinder::Value(const std::string& key) {
  bound_.push_back(key);
  if (mode_ != Mode::kRead || !config_->Has(key)) return nullptr;
  return &config_->Get(key);
}

void ConfigBinder::Emit(const std::string& key, const std::string& value) {
  written_.emplace_back(key, value);
}

// Not util's FormatDouble: this text is hashed into checkpoints (the pair-options key), so
// its format must not change.
static std::string FormatDouble(double v) {
  std::ostringstream os;
  os << std::setprecision(17) << v;
  std::string s = os.str();
  // Shortest form that round-trips.
  for (int p = 1; p <= 17; ++p) {
    std::ostringstream t;
    t << std::setprecision(p) << v;
    if (std::strtod(t.str().c_str(), nullptr) == v) return t.str();
  }
  return s;
}

void ConfigBinder::Bind(const std::string& key, int64_t* v) {
  if (const std::string* s = Value(key)) {
    const std::vector<double> d = ParseDoubleList(*s, Where(*config_, key));
    HDDNET_CHECK(d.size() == 1 && d[0] == std::floor(d[0]) && std::abs(d[0]) < 9e15,
                 Where(*config_, key), ": expected an integer, got '", *s, "'");
    *v = static_cast<int64_t>(d[0]);
  }
  if (mode_ == Mode::kWrite) Emit(key, std::to_string(*v));
}

void ConfigBinder::Bind(const std::string& key, int* v) {
  int64_t x = *v;
  if (mode_ == Mode::kRead) {
    Bind(key, &x);
    HDDNET_CHECK(x >= std::numeric_limits<int>::min() && x <= std::numeric_limits<int>::max(),
                 Where(*config_, key), ": integer out of range");
    *v = static_cast<int>(x);
  } else {
    Bind(key, &x);
  }
}

void ConfigBinder::Bind(const std::string& key, uint64_t* v) {
  if (const std::string* s = Value(key)) {
    const std::string t = Trim(*s);
    char* end = nullptr;
    errno = 0;
    const unsigned long long x = std::strtoull(t.c_str(), &end, 10);
    HDDNET_CHECK(!t.empty() && t[0] != '-' && end && *end == '\0' && errno == 0,
                 Where(*config_, key), ": expected a non-negative integer, got '", *s, "'");
    *v = x;
  }
  if (mode_ == Mode::kWrite) Emit(key, std::to_string(*v));
}

void ConfigBinder::Bind(const std::string& key, double* v) {
  if (const std::string* s = Value(key)) {
    const std::vector<double> d = ParseDoubleList(*s, Where(*config_, key));
    HDDNET_CHECK(d.size() == 1, Where(*config_, key), ": expected a number, got '", *s, "'");
    *v = d[0];
  }
  if (mode_ == Mode::kWrite) Emit(key, FormatDouble(*v));
}

void ConfigBinder::Bind(const std::string& key, bool* v) {
  if (const std::string* s = Value(key)) {
    const std::string t = ToLower(Trim(*s));
    if (t == "true" || t == "1") {
      *v = true;
    } else if (t == "false" || t == "0") {
      *v = false;
    } else {
      throw Error(Msg(Where(*config_, key), ": expected true or false, got '", *s, "'"));
    }
  }
  if (mode_ == Mode::kWrite) Emit(key, *v ? "true" : "false");
}

void ConfigBinder::Bind(const std::string& key, std::string* v) {
  if (const std::string* s = Value(key)) *v = *s;
  if (mode_ == Mode::kWrite) Emit(key, "\"" + *v + "\"");
}

void ConfigBinder::Bind(const std::string& key, std::vector<int>* v) {
  if (const std::string* s = Value(key)) *v = ParseIntList(*s, Where(*config_, key));
  if (mode_ == Mode::kWrite) {
    std::string out;
    for (int x : *v) out += (out.empty() ? "" : ", ") + std::to_string(x);
    Emit(key, "[" + out + "]");
  }
}

void ConfigBinder::Bind(const std::string& key, std::vector<double>* v) {
  if (const std::string* s = Value(key)) *v = ParseDoubleList(*s, Where(*config_, key));
  if (mode_ == Mode::kWrite) {
    std::string out;
    for (double x : *v) out += (out.empty() ? "" : ", ") + FormatDouble(x);
    Emit(key, "[" + out + "]");
  }
}

void ConfigBinder::Finish() const {
  if (mode_ != Mode::kRead) return;
  for (const auto& [key, value] : config_->values()) {
    if (std::find(bound_.begin(), bound_.end(), key) == bound_.end()) {
      throw Error(Msg("unknown config key '", key, "' (", config_->Origin(key), ")"));
    }
  }
}

std::string ConfigBinder::ToText() const {
  std::vector<std::string> sections;
  for (const auto& [key, value] : written_) {
    const std::string sec = key.substr(0, key.find('.'));
    if (std::find(sections.begin(), sections.end(), sec) == sections.end()) sections.push_back(sec);
  }
  std::ostringstream os;
  for (const auto& sec : sections) {
    if (os.tellp() > 0) os << "\n";
    os << "[" << sec << "]\n";
    for (const auto& [key, value] : written_) {
      if (key.substr(0, key.find('.')) == sec) {
        os << key.substr(key.find('.') + 1) << " = " << value << "\n";
      }
    }
  }
  return os.str();
}

}  // namespace hddnet::training
