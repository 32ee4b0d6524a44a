// Readers for the mesh formats other tools write: Wavefront OBJ, PLY (ascii, binary little and
// big endian) and STL (ascii and binary). Polygons are fan-triangulated; every error names the
// file and the line (text) or byte offset (binary) where the input went wrong.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "mesh/mesh_writer.h"

namespace mortar::mesh {

absl::StatusOr<MeshData> ReadObj(const std::string& path);
absl::StatusOr<MeshData> ReadPly(const std::string& path);
absl::StatusOr<MeshData> ReadStl(const std::string& path);

// Picks the reader by extension (.obj, .ply, .stl, any case); other extensions are an error.
absl::StatusOr<MeshData> ReadForeignMesh(const std::string& path);

}  // namespace mortar::mesh
