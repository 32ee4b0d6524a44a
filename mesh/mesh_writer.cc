#include "mesh/mesh_writer.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace mortar::mesh {

absl::StatusOr<MeshWriter> MeshWriter::Create(const std::string& path, const MeshHeader& header,
                                              bool overwrite) {
  if (header.index_bytes != 4 && header.index_bytes != 8) {
    return absl::InvalidArgumentError(
        absl::StrCat("index_bytes must be 4 or 8, not ", header.index_bytes));
  }
  if (header.index_bytes == 4 && header.vertex_count > (uint64_t{1} << 32)) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": ", header.vertex_count, " vertices need 8-byte indices, not 4"));
  }
  std::array<uint8_t, kMeshHeaderBytes> bytes = EncodeMeshHeader(header);
  // Validate the counts the same way a reader will (overflow of the implied size).
  MORTAR_RETURN_IF_ERROR(
      DecodeMeshHeader(bytes.data(), bytes.size(), header.FileBytes(), path).status());
  MORTAR_ASSIGN_OR_RETURN(AtomicFileWriter file, AtomicFileWriter::Create(path, overwrite));
  MORTAR_RETURN_IF_ERROR(file.Write(bytes.data(), bytes.size()));
  return MeshWriter(std::move(file), header);
}

absl::Status MeshWriter::AppendVertices(const double* xyz, uint64_t count) {
  if (facets_written_ > 0 || count > header_.vertex_count - vertices_written_) {
    return absl::FailedPreconditionError(absl::StrCat(
        "mesh writer: ", count, " more vertices after ", vertices_written_, " of ",
        header_.vertex_count, facets_written_ > 0 ? " (facets already started)" : ""));
  }
  for (uint64_t i = 0; i < 3 * count; ++i) {
    if (!std::isfinite(xyz[i])) {
      return absl::InvalidArgumentError(absl::StrCat("vertex ", vertices_written_ + i / 3,
                                                     " has a non-finite coordinate ", xyz[i]));
    }
  }
  vertices_written_ += count;
  return file_.Write(xyz, count * kVertexBytes);
}

absl::Status MeshWriter::AppendFacets(const uint64_t* ids, uint64_t count) {
  if (vertices_written_ != header_.vertex_count ||
      count > header_.facet_count - facets_written_) {
    return absl::FailedPreconditionError(absl::StrCat(
        "mesh writer: ", count, " more facets after ", facets_written_, " of ",
        header_.facet_count, " with ", vertices_written_, " of ", header_.vertex_count,
        " vertices written"));
  }
  for (uint64_t i = 0; i < 3 * count; ++i) {
    if (ids[i] >= header_.vertex_count) {
      return absl::InvalidArgumentError(absl::StrCat("facet ", facets_written_ + i / 3,
                                                     " uses vertex ", ids[i], " but the mesh has ",
                                                     header_.vertex_count, " vertices"));
    }
  }
  facets_written_ += count;
  if (header_.index_bytes == 8) return file_.Write(ids, count * 24);
  narrow_.resize(3 * count);
  for (uint64_t i = 0; i < 3 * count; ++i) narrow_[i] = static_cast<uint32_t>(ids[i]);
  return file_.Write(narrow_.data(), count * 12);
}

absl::Status MeshWriter::Commit() {
  if (vertices_written_ != header_.vertex_count || facets_written_ != header_.facet_count) {
    return absl::FailedPreconditionError(absl::StrCat(
        "mesh writer: wrote ", vertices_written_, "/", header_.vertex_count, " vertices and ",
        facets_written_, "/", header_.facet_count, " facets; refusing to commit"));
  }
  return file_.Commit();
}

absl::Status WriteMesh(const std::string& path, const MeshData& mesh, bool overwrite,
                       std::optional<uint32_t> index_bytes) {
  MeshHeader header;
  header.vertex_count = mesh.vertex_count();
  header.facet_count = mesh.facet_count();
  header.index_bytes = index_bytes.value_or(MinimalIndexBytes(header.vertex_count));
  MORTAR_ASSIGN_OR_RETURN(MeshWriter writer, MeshWriter::Create(path, header, overwrite));
  MORTAR_RETURN_IF_ERROR(writer.AppendVertices(mesh.xyz.data(), header.vertex_count));
  MORTAR_RETURN_IF_ERROR(writer.AppendFacets(mesh.facets.data(), header.facet_count));
  return writer.Commit();
}

}  // namespace mortar::mesh
