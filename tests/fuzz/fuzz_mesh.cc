// .mesh files (FORMATS §1): CheckMesh, the validation every reader of a mesh starts from, on any
// bytes: counts, index widths, materials, coordinates and indices, or an error naming the offset.
#include "mesh/mesh_validate.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)mortar::mesh::CheckMesh(mortar::fuzz::WriteInput(data, size, ".mesh"));
  return 0;
}
