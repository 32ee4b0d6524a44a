// OBJ text (mesh/convert_obj.cc): any bytes read as an .obj file give a mesh or an error.
#include "mesh/convert.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)mortar::mesh::ReadObj(mortar::fuzz::WriteInput(data, size, ".obj"));
  return 0;
}
