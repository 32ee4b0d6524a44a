// PLY, ascii and binary (mesh/convert_ply.cc): any bytes read as a .ply file give a mesh or an error.
#include "mesh/convert.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)mortar::mesh::ReadPly(mortar::fuzz::WriteInput(data, size, ".ply"));
  return 0;
}
