// 8-bit RGB PNG output through libpng, written to a temporary file renamed into place, so a
// failed render leaves no half-written image.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace mortar::client {

// `rgb` holds width·height·3 bytes, row-major from the top-left.
absl::Status WritePngRgb(const std::string& path, uint32_t width, uint32_t height,
                         const std::vector<uint8_t>& rgb);

}  // namespace mortar::client
