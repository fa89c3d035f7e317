// The package library's own symbol: its version, for consumers that check at run time
// what they loaded (the rest of libhddnet is the modules linked in whole).
#include "package/version.h"

namespace hddnet {

const char* PackageVersion() { return HDDNET_VERSION; }

}  // namespace hddnet
