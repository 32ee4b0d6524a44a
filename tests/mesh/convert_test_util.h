// Helpers for the converter tests: files written into a temporary directory, little/big-endian
// byte builders, and assertions on error messages.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "mesh/mesh_writer.h"
#include "tests/common/test_support.h"

namespace mortar::mesh::convert_test {

// Writes `bytes` to `name` inside `dir` and returns the path.
inline std::string WriteTemp(const testing::TempDir& dir, const std::string& name,
                             const std::string& bytes) {
  std::string path = dir.File(name);
  testing::WriteFileBytes(path, bytes);
  return path;
}

// Appends `value` to `out` in little or big endian byte order.
template <typename T>
void Put(std::string* out, T value, bool big_endian = false) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if (big_endian) {
    for (size_t i = 0; i < sizeof(T); ++i) out->push_back(bytes[sizeof(T) - 1 - i]);
  } else {
    out->append(bytes, sizeof(T));
  }
}

// Checks that `result` failed with `code` and that its message contains every fragment.
inline ::testing::AssertionResult FailsWith(const absl::StatusOr<MeshData>& result,
                                            absl::StatusCode code,
                                            std::initializer_list<std::string> fragments) {
  if (result.ok()) {
    return ::testing::AssertionFailure()
           << "expected an error, got a mesh of " << result->facet_count() << " facets";
  }
  const std::string message(result.status().message());
  if (result.status().code() != code) {
    return ::testing::AssertionFailure() << "wrong code: " << result.status();
  }
  for (const std::string& fragment : fragments) {
    if (message.find(fragment) == std::string::npos) {
      return ::testing::AssertionFailure()
             << "message \"" << message << "\" lacks \"" << fragment << "\"";
    }
  }
  return ::testing::AssertionSuccess() << message;
}

inline ::testing::AssertionResult Invalid(const absl::StatusOr<MeshData>& result,
                                          std::initializer_list<std::string> fragments) {
  return FailsWith(result, absl::StatusCode::kInvalidArgument, fragments);
}

inline std::vector<uint64_t> Ids(std::initializer_list<uint64_t> ids) { return ids; }
inline std::vector<double> Coords(std::initializer_list<double> xyz) { return xyz; }

}  // namespace mortar::mesh::convert_test
