#include "mesh/mesh_writer.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "mesh/mesh_reader.h"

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

absl::Status MeshWriter::AppendMaterials(const uint16_t* ids, uint64_t count) {
  if (header_.material_bytes != 2 || facets_written_ != header_.facet_count ||
      count > header_.facet_count - materials_written_) {
    return absl::FailedPreconditionError(absl::StrCat(
        "mesh writer: ", count, " more material ids after ", materials_written_, " of ",
        header_.material_bytes == 2 ? header_.facet_count : 0, " with ", facets_written_, " of ",
        header_.facet_count, " facets written"));
  }
  materials_written_ += count;
  return file_.Write(ids, 2 * count);
}

absl::Status MeshWriter::AppendMaterialNames(const std::vector<std::string>& names) {
  if (names_written_ || materials_written_ != (header_.material_bytes == 2 ? header_.facet_count : 0) ||
      MaterialNamesBytes(names) != header_.names_bytes || names.size() > kMaxMaterials) {
    return absl::FailedPreconditionError(absl::StrCat(
        "mesh writer: ", names.size(), " material names (", MaterialNamesBytes(names),
        " bytes) for a header of ", header_.names_bytes, " bytes, after ", materials_written_,
        " material ids"));
  }
  std::string text;
  for (const std::string& n : names) {
    if (n.find('\n') != std::string::npos || FirstInvalidUtf8(n).has_value()) {
      return absl::InvalidArgumentError(
          absl::StrCat("material name \"", n, "\" is not one line of UTF-8"));
    }
    text += n;
    text += '\n';
  }
  names_written_ = true;
  return file_.Write(text.data(), text.size());
}

uint64_t MaterialNamesBytes(const std::vector<std::string>& names) {
  uint64_t bytes = 0;
  for (const std::string& n : names) bytes += n.size() + 1;
  return bytes;
}

absl::Status MeshWriter::Commit() {
  const uint64_t want_materials = header_.material_bytes == 2 ? header_.facet_count : 0;
  if (vertices_written_ != header_.vertex_count || facets_written_ != header_.facet_count ||
      materials_written_ != want_materials || (header_.names_bytes > 0 && !names_written_)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "mesh writer: wrote ", vertices_written_, "/", header_.vertex_count, " vertices, ",
        facets_written_, "/", header_.facet_count, " facets and ", materials_written_, "/",
        want_materials, " material ids", header_.names_bytes > 0 && !names_written_
                                             ? " and no material names" : "",
        "; refusing to commit"));
  }
  return file_.Commit();
}

absl::Status WriteMesh(const std::string& path, const MeshData& mesh, bool overwrite,
                       std::optional<uint32_t> index_bytes) {
  MeshHeader header;
  header.vertex_count = mesh.vertex_count();
  header.facet_count = mesh.facet_count();
  header.index_bytes = index_bytes.value_or(MinimalIndexBytes(header.vertex_count));
  const bool materials = !mesh.materials.empty();
  if (materials && (mesh.materials.size() != header.facet_count || mesh.material_names.empty())) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": ", mesh.materials.size(), " material ids and ", mesh.material_names.size(),
        " names for ", header.facet_count, " facets"));
  }
  for (uint64_t f = 0; f < mesh.materials.size(); ++f) {
    if (mesh.materials[f] >= mesh.material_names.size()) {
      return absl::InvalidArgumentError(absl::StrCat("facet ", f, " has material id ",
                                                     mesh.materials[f], " but there are ",
                                                     mesh.material_names.size(), " names"));
    }
  }
  if (materials) {
    header.material_bytes = 2;
    header.names_bytes = MaterialNamesBytes(mesh.material_names);
  }
  MORTAR_ASSIGN_OR_RETURN(MeshWriter writer, MeshWriter::Create(path, header, overwrite));
  MORTAR_RETURN_IF_ERROR(writer.AppendVertices(mesh.xyz.data(), header.vertex_count));
  MORTAR_RETURN_IF_ERROR(writer.AppendFacets(mesh.facets.data(), header.facet_count));
  if (materials) {
    MORTAR_RETURN_IF_ERROR(writer.AppendMaterials(mesh.materials.data(), header.facet_count));
    MORTAR_RETURN_IF_ERROR(writer.AppendMaterialNames(mesh.material_names));
  }
  return writer.Commit();
}

}  // namespace mortar::mesh
