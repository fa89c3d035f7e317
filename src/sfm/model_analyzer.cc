#include "sfm/model_analyzer.h"

#include <cstdio>
#include <map>
#include <sstream>

#include "sfm/colmap_runner.h"
#include "util/error.h"
#include "util/misc.h"

namespace hddnet {

ModelStatistics ParseModelAnalyzerOutput(const std::string& text) {
  // Label -> value text. Lines may carry a glog prefix ("I1212 ... model.cc:440] Points: 5").
  std::map<std::string, std::string> values;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const size_t bracket = line.find("] ");
    if (bracket != std::string::npos && (line[0] == 'I' || line[0] == 'W')) line = line.substr(bracket + 2);
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    values[Trim(line.substr(0, colon))] = Trim(line.substr(colon + 1));
  }
  auto get = [&](const std::string& label) -> std::string {
    auto it = values.find(label);
    HDDNET_CHECK(it != values.end(), "model_analyzer output has no '", label, ":' line");
    std::string v = it->second;
    if (v.size() > 2 && v.compare(v.size() - 2, 2, "px") == 0) v.resize(v.size() - 2);
    return v;
  };
  auto number = [&](const std::string& label) {
    const std::string v = get(label);
    char* end = nullptr;
    const double d = std::strtod(v.c_str(), &end);
    HDDNET_CHECK(end != v.c_str() && *end == '\0', "model_analyzer output: '", label, ": ", v,
                 "' is not a number");
    return d;
  };
  ModelStatistics s;
  s.cameras = static_cast<int>(number("Cameras"));
  s.images = static_cast<int>(number("Images"));
  s.registered_images = static_cast<int>(number("Registered images"));
  s.points = static_cast<int64_t>(number("Points"));
  s.observations = static_cast<int64_t>(number("Observations"));
  s.mean_track_length = number("Mean track length");
  s.mean_observations_per_image = number("Mean observations per image");
  s.mean_reprojection_error = number("Mean reprojection error");
  return s;
}

ModelStatistics AnalyzeModel(const std::string& colmap_executable, const std::string& model_path,
                             const std::string& log_path) {
  // A log of its own, so that parsing sees this run's lines only.
  std::remove(log_path.c_str());
  RunColmap(colmap_executable, {"model_analyzer", "--path", model_path}, log_path);
  try {
    ModelStatistics s = ParseModelAnalyzerOutput(ReadFileToString(log_path));
    s.path = model_path;
    return s;
  } catch (const Error& e) {
    throw Error(Msg("model ", model_path, ": ", e.what(), " (log: ", log_path, ")"));
  }
}

std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\u%04x", c);
          out += buf;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

std::string ModelStatisticsToJson(const ModelStatistics& s, int indent) {
  const std::string pad(indent, ' ');
  const std::string close(indent >= 2 ? indent - 2 : 0, ' ');
  std::ostringstream o;
  o.precision(10);
  o << "{\n"
    << pad << "\"path\": " << JsonString(s.path) << ",\n"
    << pad << "\"cameras\": " << s.cameras << ",\n"
    << pad << "\"images\": " << s.images << ",\n"
    << pad << "\"registered_images\": " << s.registered_images << ",\n"
    << pad << "\"points\": " << s.points << ",\n"
    << pad << "\"observations\": " << s.observations << ",\n"
    << pad << "\"mean_track_length\": " << s.mean_track_length << ",\n"
    << pad << "\"mean_observations_per_image\": " << s.mean_observations_per_image << ",\n"
    << pad << "\"mean_reprojection_error\": " << s.mean_reprojection_error << "\n"
    << close << "}";
  return o.str();
}

}  // namespace hddnet
