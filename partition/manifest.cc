#include "partition/manifest.h"

#include <algorithm>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <type_traits>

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

// A field that is not what the manifest needs (the message says which and why).
struct BadField : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// parent[key] as a T, which must be an integer in T's range: nlohmann's get<T>() casts a float
// or an out-of-range number as it is, which is undefined for values T cannot hold.
template <typename T>
T Integer(const json& parent, const char* key) {
  const json& v = parent.at(key);
  bool ok = false;
  T out{};
  if (v.is_number_unsigned()) {
    const uint64_t u = v.get<uint64_t>();
    ok = u <= static_cast<uint64_t>(std::numeric_limits<T>::max());
    out = static_cast<T>(u);
  } else if (v.is_number_integer()) {
    const int64_t i = v.get<int64_t>();
    ok = std::is_signed_v<T> ? i >= static_cast<int64_t>(std::numeric_limits<T>::min()) &&
                                   i <= static_cast<int64_t>(std::numeric_limits<T>::max())
                             : i >= 0;
    out = static_cast<T>(i);
  }
  if (!ok) {
    throw BadField(absl::StrCat("\"", key, "\" is ", v.dump().substr(0, 40),
                                ", not an integer in [", std::numeric_limits<T>::min(), ", ",
                                std::numeric_limits<T>::max(), "]"));
  }
  return out;
}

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
    m.version = Integer<int>(j, "version");
    const json& mesh = j.at("mesh");
    m.mesh.path = mesh.at("path").get<std::string>();
    m.mesh.bytes = Integer<uint64_t>(mesh, "bytes");
    m.mesh.facet_count = Integer<uint64_t>(mesh, "facet_count");
    m.mesh.vertex_count = Integer<uint64_t>(mesh, "vertex_count");
    m.mesh.sha256_first_mib = mesh.at("sha256_first_mib").get<std::string>();
    m.bbox = j.at("bbox").get<std::array<double, 6>>();
    m.min_facets_per_chunk = Integer<uint64_t>(j, "min_facets_per_chunk");
    m.header_bits = Integer<int>(j, "header_bits");
    m.ranks = Integer<int>(j, "ranks");
    if (m.header_bits < 0 || m.header_bits > 64) {
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": header_bits ", m.header_bits, " outside [0, 64]"));
    }
    if (m.version == 2) {
      m.max_facets_per_chunk = Integer<uint64_t>(j, "max_facets_per_chunk");
      m.material_bytes = Integer<uint32_t>(j, "material_bytes");
      m.materials = j.at("materials").get<std::vector<std::string>>();
      if (m.material_bytes != 0 && m.material_bytes != 2) {
        return absl::InvalidArgumentError(
            absl::StrCat(source, ": material_bytes ", m.material_bytes, " (0 or 2 expected)"));
      }
    }
    for (const json& c : j.at("chunks")) {
      ChunkInfo info;
      info.header = Integer<uint64_t>(c, "header");
      info.header_bits = m.version == 1 ? m.header_bits : Integer<int32_t>(c, "header_bits");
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
      info.rank = Integer<int32_t>(c, "rank");
      info.facet_count = Integer<uint64_t>(c, "facet_count");
      info.vertex_count = Integer<uint64_t>(c, "vertex_count");
      info.aabb = c.at("aabb").get<std::array<double, 6>>();
      m.chunks.push_back(info);
    }
    return m;
  } catch (const json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": bad manifest: ", e.what()));
  } catch (const BadField& e) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": bad manifest: ", e.what()));
  }
}

}  // namespace mortar::partition
