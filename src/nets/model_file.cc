#include "nets/model_file.h"

#include <cstring>
#include <sstream>

#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"

namespace hddnet::nets {

namespace {

constexpr char kMagic[8] = {'H', 'D', 'D', 'N', 'E', 'T', 'M', 'F'};

// Tensors stored in a model file: learnt parameters and batch-norm statistics.
// "fixed_" buffers (filter banks) are derived from the configuration, and
// num_batches_tracked is irrelevant once trained.
std::vector<std::pair<std::string, torch::Tensor>> StoredTensors(HDDNet& model) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& p : model->named_parameters()) out.emplace_back(p.key(), p.value());
  for (const auto& b : model->named_buffers()) {
    const std::string& name = b.key();
    if (name.find("fixed_") != std::string::npos) continue;
    if (name.find("num_batches_tracked") != std::string::npos) continue;
    out.emplace_back(name, b.value());
  }
  return out;
}

class Writer {
 public:
  template <typename T>
  void Pod(const T& v) { Raw(&v, sizeof(T)); }
  void Raw(const void* p, size_t n) { buf_.append(static_cast<const char*>(p), n); }
  void Str(const std::string& s) {
    Pod<uint64_t>(s.size());
    Raw(s.data(), s.size());
  }
  std::string& buf() { return buf_; }

 private:
  std::string buf_;
};

class Reader {
 public:
  Reader(const std::string& buf, size_t end, const std::string& path)
      : buf_(buf), end_(end), path_(path) {}
  void Raw(void* p, size_t n) {
    HDDNET_CHECK(n <= end_ - pos_, "model file '", path_, "' is truncated or corrupt");
    std::memcpy(p, buf_.data() + pos_, n);
    pos_ += n;
  }
  template <typename T>
  T Pod() {
    T v;
    Raw(&v, sizeof(T));
    return v;
  }
  std::string Str() {
    const auto n = Pod<uint64_t>();
    HDDNET_CHECK(n <= end_ - pos_, "model file '", path_, "' is truncated or corrupt");
    std::string s = buf_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  size_t pos() const { return pos_; }

 private:
  const std::string& buf_;
  size_t end_, pos_ = 0;
  const std::string& path_;
};

std::string MetadataToText(const std::map<std::string, std::string>& m) {
  std::ostringstream os;
  for (const auto& [k, v] : m) {
    HDDNET_CHECK(k.find('\n') == std::string::npos && k.find('=') == std::string::npos,
                 "model metadata key '", k, "' may not contain '=' or newlines");
    std::string e;
    for (char c : v) e += (c == '\n') ? std::string("\\n") : (c == '\\') ? std::string("\\\\") : std::string(1, c);
    os << k << "=" << e << "\n";
  }
  return os.str();
}

std::map<std::string, std::string> MetadataFromText(const std::string& t) {
  std::map<std::string, std::string> m;
  for (const auto& line : Split(t, '\n')) {
    if (line.empty()) continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos) continue;
    std::string v, raw = line.substr(eq + 1);
    for (size_t i = 0; i < raw.size(); ++i) {
      if (raw[i] == '\\' && i + 1 < raw.size()) {
        v += raw[i + 1] == 'n' ? '\n' : raw[i + 1];
        ++i;
      } else {
        v += raw[i];
      }
    }
    m[line.substr(0, eq)] = v;
  }
  return m;
}

// Validates magic, version and checksum, and reads the header. The returned reader is
// positioned at the tensor table.
struct Parsed {
  ModelFileInfo info;
  size_t tensors_offset = 0;
};

Parsed Parse(const std::string& path, const std::string& buf) {
  Parsed p;
  p.info.path = path;
  p.info.hash = HashString(buf);
  HDDNET_CHECK(buf.size() >= sizeof(kMagic) + 4 && std::memcmp(buf.data(), kMagic, 8) == 0,
               "'", path, "' is not an HDD-Net model file (bad magic)");
  uint32_t version;
  std::memcpy(&version, buf.data() + 8, 4);
  p.info.format_version = static_cast<int>(version);
  HDDNET_CHECK(version == ModelConfig::kFormatVersion, "model file '", path,
               "' has format version ", version, "; this build reads version ",
               ModelConfig::kFormatVersion);
  HDDNET_CHECK(buf.size() >= 12 + 8, "model file '", path, "' is truncated");
  const size_t body = buf.size() - 8;
  uint64_t stored;
  std::memcpy(&stored, buf.data() + body, 8);
  Fnv1a64 h;
  h.Update(buf.data(), body);
  HDDNET_CHECK(h.Digest() == stored, "model file '", path,
               "' is truncated or corrupt (checksum mismatch)");
  Reader r(buf, body, path);
  char skip[12];
  r.Raw(skip, 12);
  try {
    p.info.config = ModelConfig::FromText(r.Str());
  } catch (const Error& e) {
    throw Error(Msg("model file '", path, "': invalid configuration: ", e.what()));
  }
  p.info.metadata = MetadataFromText(r.Str());
  p.tensors_offset = r.pos();
  return p;
}

}  // namespace

bool ModelFileInfo::IsTrained() const { return UntrainedParts().empty(); }

std::string ModelFileInfo::UntrainedParts() const {
  auto it = metadata.find("training_steps");
  if (it == metadata.end() || std::atol(it->second.c_str()) <= 0) return "detector,descriptor";
  auto parts = metadata.find("trained_parts");
  if (parts == metadata.end()) return "";  // older files: trained as a whole
  std::string missing;
  for (const char* p : {"detector", "descriptor"}) {
    if (parts->second.find(p) == std::string::npos)
      missing += std::string(missing.empty() ? "" : ",") + p;
  }
  return missing;
}

void SaveModelFile(const std::string& path, HDDNet& model,
                   const std::map<std::string, std::string>& metadata) {
  Writer w;
  w.Raw(kMagic, sizeof(kMagic));
  w.Pod<uint32_t>(ModelConfig::kFormatVersion);
  w.Str(model->config().ToText());
  w.Str(MetadataToText(metadata));
  const auto tensors = StoredTensors(model);
  w.Pod<uint32_t>(static_cast<uint32_t>(tensors.size()));
  for (const auto& [name, t] : tensors) {
    auto c = t.detach().to(torch::kCPU, torch::kFloat32).contiguous();
    w.Str(name);
    w.Pod<uint32_t>(static_cast<uint32_t>(c.dim()));
    for (int64_t d : c.sizes()) w.Pod<int64_t>(d);
    w.Raw(c.data_ptr<float>(), static_cast<size_t>(c.numel()) * sizeof(float));
  }
  Fnv1a64 h;
  h.Update(w.buf().data(), w.buf().size());
  w.Pod<uint64_t>(h.Digest());
  WriteFileAtomic(path, w.buf());
}

ModelFileInfo ReadModelFileInfo(const std::string& path) {
  return Parse(path, ReadFileToString(path)).info;
}

HDDNet LoadModelFile(const std::string& path, ModelFileInfo* info) {
  const std::string buf = ReadFileToString(path);
  Parsed p = Parse(path, buf);
  HDDNet model(p.info.config);
  std::map<std::string, torch::Tensor> expected;
  for (auto& [name, t] : StoredTensors(model)) expected[name] = t;
  Reader r(buf, buf.size() - 8, path);
  std::vector<char> skip(p.tensors_offset);
  r.Raw(skip.data(), skip.size());
  const auto n = r.Pod<uint32_t>();
  torch::NoGradGuard no_grad;
  for (uint32_t i = 0; i < n; ++i) {
    const std::string name = r.Str();
    const auto ndim = r.Pod<uint32_t>();
    HDDNET_CHECK(ndim <= 8, "model file '", path, "' is corrupt (tensor '", name, "')");
    std::vector<int64_t> shape(ndim);
    for (auto& d : shape) d = r.Pod<int64_t>();
    auto it = expected.find(name);
    HDDNET_CHECK(it != expected.end(), "model file '", path, "' does not match its configuration: ",
                 "unexpected tensor '", name, "'");
    HDDNET_CHECK(it->second.sizes() == torch::IntArrayRef(shape), "model file '", path,
                 "' does not match its configuration: tensor '", name, "' has shape ",
                 torch::IntArrayRef(shape), ", the configuration needs ", it->second.sizes());
    torch::Tensor t = torch::empty(shape, torch::kFloat32);
    r.Raw(t.data_ptr<float>(), static_cast<size_t>(t.numel()) * sizeof(float));
    it->second.copy_(t);
    expected.erase(it);
  }
  HDDNET_CHECK(expected.empty(), "model file '", path, "' does not match its configuration: ",
               "missing tensor '", expected.empty() ? "" : expected.begin()->first, "'");
  if (info) *info = p.info;
  return model;
}

}  // namespace hddnet::nets
