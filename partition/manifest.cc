#include "partition/manifest.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "common/check.h"
#include "common/status_macros.h"
#include "mesh/mesh_reader.h"
#include "nlohmann/json.hpp"
#include "partition/scene_chunk.h"
#include "partition/sha256.h"

namespace mortar::partition {
namespace {

using nlohmann::json;

}  // namespace

absl::StatusOr<MeshIdentity> IdentifyMesh(const std::string& path) {
  MORTAR_ASSIGN_OR_RETURN(mesh::MeshFile mesh, mesh::MeshFile::Open(path));
  MeshIdentity id;
  id.path = path;
  id.bytes = mesh.file().size();
  id.facet_count = mesh.header().facet_count;
  id.vertex_count = mesh.header().vertex_count;
  std::vector<uint8_t> head(std::min<uint64_t>(id.bytes, 1 << 20));
  MORTAR_RETURN_IF_ERROR(mesh.file().ReadAt(0, head.data(), head.size()));
  id.sha256_first_mib = Sha256Hex({{head.data(), head.size()}});
  return id;
}

std::string Manifest::ChunkFile(size_t i) const {
  const ChunkInfo& c = chunks[i];
  return version == 1 ? ChunkFileNameV1(c.header, header_bits)
                      : ChunkFileName(c.header, c.header_bits);
}

std::string ManifestJson(const Manifest& m) {
  MORTAR_CHECK(m.version == kManifestVersion);
  MORTAR_CHECK(m.chunk_sha256.size() == m.chunks.size());
  json chunks = json::array();
  for (size_t i = 0; i < m.chunks.size(); ++i) {
    const ChunkInfo& c = m.chunks[i];
    chunks.push_back({{"header", c.header},
                      {"header_bits", c.header_bits},
                      {"file", m.ChunkFile(i)},
                      {"rank", c.rank},
                      {"facet_count", c.facet_count},
                      {"vertex_count", c.vertex_count},
                      {"aabb", c.aabb},
                      {"sha256", m.chunk_sha256[i]}});
  }
  json j = {
      {"format", "mortar-chunks"},
      {"version", kManifestVersion},
      {"max_facets_per_chunk", m.max_facets_per_chunk},
      {"material_bytes", m.material_bytes},
      {"materials", m.materials},
      {"mesh",
       {{"path", m.mesh.path},
        {"bytes", m.mesh.bytes},
        {"facet_count", m.mesh.facet_count},
        {"vertex_count", m.mesh.vertex_count},
        {"sha256_first_mib", m.mesh.sha256_first_mib}}},
      {"bbox", m.bbox},
      {"min_facets_per_chunk", m.min_facets_per_chunk},
      {"header_bits", m.header_bits},
      {"ranks", m.ranks},
      {"max_exchange_bytes", m.max_exchange_bytes},
      {"exchange_rounds", m.exchange_rounds},
      {"chunks", chunks},
      {"timings_s",
       {{"load", m.times.load},
        {"morton", m.times.morton},
        {"assign", m.times.assign},
        {"exchange", m.times.exchange},
        {"remap", m.times.remap},
        {"write", m.times.write},
        {"total", m.times.total}}},
      {"peak_rss_bytes_per_rank", m.peak_rss_bytes_per_rank},
  };
  return j.dump(1) + "\n";
}

absl::StatusOr<Manifest> ParseManifest(const std::string& text, const std::string& source) {
  json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": not valid JSON"));
  }
  try {
    if (j.at("format") != "mortar-chunks" || (j.at("version") != 1 && j.at("version") != 2)) {
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": not a mortar-chunks version 1 or 2 manifest"));
    }
    Manifest m;
    m.version = j.at("version").get<int>();
    const json& mesh = j.at("mesh");
    m.mesh.path = mesh.at("path").get<std::string>();
    m.mesh.bytes = mesh.at("bytes").get<uint64_t>();
    m.mesh.facet_count = mesh.at("facet_count").get<uint64_t>();
    m.mesh.vertex_count = mesh.at("vertex_count").get<uint64_t>();
    m.mesh.sha256_first_mib = mesh.at("sha256_first_mib").get<std::string>();
    m.bbox = j.at("bbox").get<std::array<double, 6>>();
    m.min_facets_per_chunk = j.at("min_facets_per_chunk").get<uint64_t>();
    m.header_bits = j.at("header_bits").get<int>();
    m.ranks = j.at("ranks").get<int>();
    if (m.header_bits < 0 || m.header_bits > 64) {
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": header_bits ", m.header_bits, " outside [0, 64]"));
    }
    if (m.version == 2) {
      m.max_facets_per_chunk = j.at("max_facets_per_chunk").get<uint64_t>();
      m.material_bytes = j.at("material_bytes").get<uint32_t>();
      m.materials = j.at("materials").get<std::vector<std::string>>();
      if (m.material_bytes != 0 && m.material_bytes != 2) {
        return absl::InvalidArgumentError(
            absl::StrCat(source, ": material_bytes ", m.material_bytes, " (0 or 2 expected)"));
      }
    }
    for (const json& c : j.at("chunks")) {
      ChunkInfo info;
      info.header = c.at("header").get<uint64_t>();
      info.header_bits = m.version == 1 ? m.header_bits : c.at("header_bits").get<int32_t>();
      if (info.header_bits < m.header_bits || info.header_bits > 64 ||
          (info.header_bits < 64 && (info.header >> info.header_bits) != 0)) {
        return absl::InvalidArgumentError(absl::StrCat(source, ": chunk ", m.chunks.size(),
                                                       ": header ", info.header, " of ",
                                                       info.header_bits, " bits"));
      }
      if (m.version == 2) {
        std::string sha = c.at("sha256").get<std::string>();
        if (sha.size() != 64 || sha.find_first_not_of("0123456789abcdef") != std::string::npos) {
          return absl::InvalidArgumentError(absl::StrCat(source, ": chunk ", m.chunks.size(),
                                                         ": sha256 \"", sha.substr(0, 80),
                                                         "\" is not 64 lowercase hex digits"));
        }
        m.chunk_sha256.push_back(std::move(sha));
      }
      info.rank = c.at("rank").get<int32_t>();
      info.facet_count = c.at("facet_count").get<uint64_t>();
      info.vertex_count = c.at("vertex_count").get<uint64_t>();
      info.aabb = c.at("aabb").get<std::array<double, 6>>();
      m.chunks.push_back(info);
    }
    return m;
  } catch (const json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": bad manifest: ", e.what()));
  }
}

}  // namespace mortar::partition
