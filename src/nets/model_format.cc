#include "nets/model_format.h"

#include <cstdlib>
#include <cstring>
#include <limits>
#include <set>
#include <sstream>

#include "util/error.h"
#include "util/hash.h"
#include "util/misc.h"

namespace hddnet::nets {
namespace {

constexpr char kMagic[8] = {'H', 'D', 'D', 'N', 'E', 'T', 'M', 'F'};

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

// Reads up to `end`; every read is bounds-checked, so a corrupt length cannot read past it.
class Reader {
 public:
  Reader(const std::string& buf, size_t end, const std::string& path)
      : buf_(buf), end_(end), path_(path) {}
  void Raw(void* p, size_t n) {
    Skip(n);
    std::memcpy(p, buf_.data() + pos_ - n, n);
  }
  void Skip(size_t n) {
    HDDNET_CHECK(n <= end_ - pos_, "model file '", path_, "' is truncated or corrupt");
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
  size_t left() const { return end_ - pos_; }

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

size_t ModelFileTensor::NumElements() const {
  size_t n = 1;
  for (int64_t d : shape) n *= static_cast<size_t>(d);
  return n;
}

std::string EncodeModelFile(const ModelConfig& config,
                            const std::map<std::string, std::string>& metadata,
                            const std::vector<ModelFileTensor>& tensors) {
  Writer w;
  w.Raw(kMagic, sizeof(kMagic));
  w.Pod<uint32_t>(ModelConfig::kFormatVersion);
  w.Str(config.ToText());
  w.Str(MetadataToText(metadata));
  w.Pod<uint32_t>(static_cast<uint32_t>(tensors.size()));
  for (const auto& t : tensors) {
    HDDNET_CHECK(t.shape.size() <= kMaxTensorDims, "tensor '", t.name, "' has ",
                 t.shape.size(), " dimensions");
    w.Str(t.name);
    w.Pod<uint32_t>(static_cast<uint32_t>(t.shape.size()));
    for (int64_t d : t.shape) w.Pod<int64_t>(d);
    w.Raw(t.data, t.NumElements() * sizeof(float));
  }
  Fnv1a64 h;
  h.Update(w.buf().data(), w.buf().size());
  w.Pod<uint64_t>(h.Digest());
  return std::move(w.buf());
}

ModelFileContents ParseModelFile(const std::string& path, const std::string& buf,
                                 bool header_only) {
  ModelFileContents contents;
  ModelFileInfo& info = contents.info;
  info.path = path;
  info.hash = HashString(buf);
  HDDNET_CHECK(buf.size() >= sizeof(kMagic) + 4 && std::memcmp(buf.data(), kMagic, 8) == 0,
               "'", path, "' is not an HDD-Net model file (bad magic)");
  uint32_t version;
  std::memcpy(&version, buf.data() + 8, 4);
  info.format_version = static_cast<int>(version);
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
  r.Skip(12);
  try {
    info.config = ModelConfig::FromText(r.Str());
  } catch (const Error& e) {
    throw Error(Msg("model file '", path, "': invalid configuration: ", e.what()));
  }
  info.metadata = MetadataFromText(r.Str());
  if (header_only) return contents;

  const auto n = r.Pod<uint32_t>();
  std::set<std::string> names;
  for (uint32_t i = 0; i < n; ++i) {
    ModelFileTensor t;
    t.name = r.Str();
    HDDNET_CHECK(names.insert(t.name).second, "model file '", path, "' is corrupt (tensor '",
                 t.name, "' twice)");
    const auto ndim = r.Pod<uint32_t>();
    HDDNET_CHECK(ndim <= kMaxTensorDims, "model file '", path, "' is corrupt (tensor '", t.name,
                 "' has ", ndim, " dimensions)");
    // The element count is bounded by the bytes left, checked before each multiplication
    // so that huge or negative dimensions cannot overflow it.
    size_t elements = 1;
    for (uint32_t d = 0; d < ndim; ++d) {
      const auto dim = r.Pod<int64_t>();
      HDDNET_CHECK(dim >= 0, "model file '", path, "' is corrupt (tensor '", t.name,
                   "' has dimension ", dim, ")");
      t.shape.push_back(dim);
      if (dim != 0 && elements != 0) {
        HDDNET_CHECK(static_cast<uint64_t>(dim) <= r.left() / sizeof(float) / elements,
                     "model file '", path, "' is truncated or corrupt (tensor '", t.name,
                     "' is larger than the file)");
      }
      elements *= static_cast<size_t>(dim);
    }
    t.offset = r.pos();
    r.Skip(elements * sizeof(float));
    contents.tensors.push_back(std::move(t));
  }
  HDDNET_CHECK(r.left() == 0, "model file '", path, "' is corrupt (", r.left(),
               " bytes after the last tensor)");
  return contents;
}

}  // namespace hddnet::nets
