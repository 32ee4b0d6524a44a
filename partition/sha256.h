// SHA-256 in lowercase hex (OpenSSL), of a file's bytes as they are written or read.
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "common/file_io.h"

namespace mortar::partition {

// SHA-256 of bytes given in pieces.
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(const void* data, size_t bytes);
  // The digest of everything given, 64 lowercase hex digits (once: it ends the computation).
  std::string Hex();

 private:
  struct Context;
  std::unique_ptr<Context> ctx_;
};

// The SHA-256 of the concatenation of `parts`, 64 lowercase hex digits.
std::string Sha256Hex(const std::vector<ConstBytes>& parts);
// DataLoss when `got` is not `want` (both lowercase hex): "<path>: damaged: SHA-256 <got>, the
// manifest says <want>". OK when they are equal.
absl::Status Sha256Mismatch(const std::string& path, std::string_view got, std::string_view want);

}  // namespace mortar::partition
