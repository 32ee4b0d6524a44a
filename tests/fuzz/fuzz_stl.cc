// STL, ascii and binary (mesh/convert_stl.cc): any bytes read as an .stl file give a mesh or an error.
#include "mesh/convert.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)mortar::mesh::ReadStl(mortar::fuzz::WriteInput(data, size, ".stl"));
  return 0;
}
