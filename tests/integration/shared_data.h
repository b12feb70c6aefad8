#pragma once
// Where the integration tests find the shared real data (../shared/data; tests/CMakeLists.txt passes its path).
#include <string>

#ifndef GEOLOC_SHARED_DATA_DIR
#error "GEOLOC_SHARED_DATA_DIR must point to ../shared/data"
#endif

namespace geoloc {

// The folder of one dataset of ../shared/data, e.g. "chia-nadir-drone".
inline std::string SharedDataset(const std::string& name) { return std::string(GEOLOC_SHARED_DATA_DIR) + "/" + name; }

}  // namespace geoloc
