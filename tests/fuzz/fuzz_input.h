// What the fuzz harnesses share: the readers take paths, so each input is written to a file of
// this process's own (in /dev/shm when there is one) under the extension the reader dispatches on.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace mortar::fuzz {

// The path `data` was written to, ending in `extension` (".obj", ...); the same path each call.
inline std::string WriteInput(const uint8_t* data, size_t size, const std::string& extension) {
  static const std::string dir = [] {
    const char* shm = "/dev/shm";
    const char* tmp = std::getenv("TMPDIR");
    return std::string(access(shm, W_OK) == 0 ? shm : (tmp != nullptr ? tmp : "/tmp"));
  }();
  const std::string path = dir + "/mortar-fuzz-" + std::to_string(getpid()) + extension;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) std::abort();
  if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  return path;
}

}  // namespace mortar::fuzz
