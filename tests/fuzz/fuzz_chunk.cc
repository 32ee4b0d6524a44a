// Chunk files (FORMATS §3, versions 1 and 2): ReadChunkFile on any bytes, with and without a
// digest to check against.
#include "partition/scene_chunk.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = mortar::fuzz::WriteInput(data, size, ".mchunk");
  (void)mortar::partition::ReadChunkFile(path);
  (void)mortar::partition::ReadChunkFile(path, std::string(64, 'a'));
  return 0;
}
