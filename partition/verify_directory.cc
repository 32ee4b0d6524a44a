#include "partition/verify_directory.h"

#include <filesystem>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "common/mpi_util.h"
#include "common/status_macros.h"
#include "partition/manifest.h"
#include "partition/scene_chunk.h"

namespace mortar::partition {
namespace {

namespace fs = std::filesystem;

// The chunk file of entry `i`, read and checked against the manifest.
absl::Status CheckChunk(const Manifest& m, const std::string& dir, size_t i, uint64_t& bytes) {
  const ChunkInfo& info = m.chunks[i];
  const std::string path = (fs::path(dir) / m.ChunkFile(i)).string();
  MORTAR_ASSIGN_OR_RETURN(SceneChunk c,
                          ReadChunkFile(path, m.version == 2 ? m.chunk_sha256[i] : ""));
  MORTAR_RETURN_IF_ERROR(CheckChunkAgainstEntry(c, info, m.materials.size(), path));
  bytes += c.FileBytes();
  return absl::OkStatus();
}

absl::Status CheckAgainstMesh(const Manifest& m, const std::string& manifest_path,
                              const std::string& mesh_path) {
  uint64_t facets = 0;
  for (const ChunkInfo& c : m.chunks) facets += c.facet_count;
  if (facets != m.mesh.facet_count) {
    return absl::DataLossError(absl::StrCat(manifest_path, ": the chunks hold ", facets,
                                            " facets, the mesh ", m.mesh.facet_count));
  }
  if (mesh_path.empty()) return absl::OkStatus();
  MORTAR_ASSIGN_OR_RETURN(const MeshIdentity mesh, IdentifyMesh(mesh_path));
  if (mesh.bytes != m.mesh.bytes || mesh.facet_count != m.mesh.facet_count ||
      mesh.vertex_count != m.mesh.vertex_count ||
      mesh.sha256_first_mib != m.mesh.sha256_first_mib) {
    return absl::FailedPreconditionError(
        absl::StrCat(manifest_path, ": made from another mesh than ", mesh_path, " (", m.mesh.bytes,
                     " bytes, ", m.mesh.facet_count, " facets against ", mesh.bytes, " bytes, ",
                     mesh.facet_count, " facets, or another SHA-256 of the first MiB)"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckChunkAgainstEntry(const SceneChunk& chunk, const ChunkInfo& info,
                                    size_t material_count, const std::string& path) {
  if (chunk.header != info.header || chunk.facet_count() != info.facet_count ||
      chunk.vertex_count() != info.vertex_count || chunk.header_bits != info.header_bits) {
    return absl::DataLossError(absl::StrCat(path, ": does not match manifest.json (header ",
                                            info.header, ", ", info.facet_count, " facets)"));
  }
  if (chunk.materials.size() != (material_count > 0 ? chunk.facet_count() : 0)) {
    return absl::DataLossError(
        absl::StrCat(path, ": ", chunk.materials.size(), " material ids for ", chunk.facet_count(),
                     " facets, but manifest.json lists ", material_count, " materials"));
  }
  for (uint64_t i = 0; i < chunk.materials.size(); ++i) {
    if (chunk.materials[i] >= material_count) {
      return absl::DataLossError(absl::StrCat(
          path, ": local facet ", i, " (global id ", chunk.global_ids[i], "): material ",
          chunk.materials[i], " is not below the ", material_count, " materials of manifest.json"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<VerifiedDirectory> VerifyChunkDirectory(MPI_Comm comm, const std::string& dir,
                                                       const std::string& mesh_path) {
  const int rank = CommRank(comm), ranks = CommSize(comm);
  const std::string manifest_path = (fs::path(dir) / "manifest.json").string();
  std::string text;
  absl::Status st;
  if (rank == 0) {
    absl::StatusOr<std::string> read = ReadWholeFile(manifest_path);
    st = read.status();
    if (read.ok()) text = std::move(*read);
  }
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, st));
  MORTAR_RETURN_IF_ERROR(BroadcastString(comm, text));
  absl::StatusOr<Manifest> m = ParseManifest(text, manifest_path);
  MORTAR_RETURN_IF_ERROR(m.status());  // the same text on every rank: the same answer

  uint64_t bytes = 0;
  st = rank == 0 ? CheckAgainstMesh(*m, manifest_path, mesh_path) : absl::OkStatus();
  for (size_t i = static_cast<size_t>(rank); i < m->chunks.size() && st.ok(); i += ranks) {
    st = CheckChunk(*m, dir, i, bytes);
  }
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, st));
  std::vector<uint64_t> total = {bytes};
  MORTAR_RETURN_IF_ERROR(AllreduceSum(comm, total));
  VerifiedDirectory v;
  v.version = m->version;
  v.chunks = m->chunks.size();
  v.facets = m->mesh.facet_count;
  v.bytes = total[0];
  v.digests = m->version == 2;
  return v;
}

}  // namespace mortar::partition
