// SHA-256 in lowercase hex (OpenSSL), of a file's bytes as they are written or read.
#pragma once

#include <string>
#include <vector>

#include "common/file_io.h"

namespace mortar::partition {

// The SHA-256 of the concatenation of `parts`, 64 lowercase hex digits.
std::string Sha256Hex(const std::vector<ConstBytes>& parts);

}  // namespace mortar::partition
