#include "partition/scene_chunk.h"

#include <cstring>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/file_io.h"
#include "common/check.h"
#include "common/status_macros.h"
#include "partition/sha256.h"

namespace mortar::partition {
namespace {

constexpr char kChunkMagic[8] = {'M', 'O', 'R', 'T', 'C', 'H', 'N', 'K'};

std::array<uint8_t, kChunkHeaderBytes> EncodeChunkHeader(const SceneChunk& c) {
  std::array<uint8_t, kChunkHeaderBytes> b{};
  const uint32_t bits = static_cast<uint32_t>(c.header_bits);
  const uint64_t nv = c.vertex_count(), nf = c.facet_count();
  std::memcpy(b.data(), kChunkMagic, 8);
  std::memcpy(b.data() + 8, &kChunkVersion, 4);
  std::memcpy(b.data() + 12, &bits, 4);
  std::memcpy(b.data() + 16, &c.header, 8);
  std::memcpy(b.data() + 24, &nv, 8);
  std::memcpy(b.data() + 32, &nf, 8);
  std::memcpy(b.data() + 40, c.aabb.data(), 48);
  const uint32_t material_bytes = c.materials.empty() ? 0 : 2;
  std::memcpy(b.data() + 88, &material_bytes, 4);
  return b;
}

}  // namespace

uint64_t SceneChunk::FileBytes() const {
  return kChunkHeaderBytes + 24 * vertex_count() + 20 * facet_count() + 2 * materials.size();
}

std::string ChunkFileName(uint64_t header, int header_bits) {
  const int digits = std::max(1, (header_bits + 3) / 4);
  return absl::StrFormat("chunk-%d-%0*x.mchunk", header_bits, digits, header);
}

std::string ChunkFileNameV1(uint64_t header, int header_bits) {
  const int digits = std::max(1, (header_bits + 3) / 4);
  return absl::StrFormat("chunk-%0*x.mchunk", digits, header);
}

void ComputeAabb(SceneChunk& chunk) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  double lo[3] = {kInf, kInf, kInf}, hi[3] = {-kInf, -kInf, -kInf};
  const double* v = chunk.xyz.data();
  for (uint64_t i = 0; i < chunk.vertex_count(); ++i, v += 3) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], v[a]);
      hi[a] = std::max(hi[a], v[a]);
    }
  }
  chunk.aabb = {lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]};
}

absl::Status WriteChunkFile(const std::string& path, const SceneChunk& chunk,
                            std::string* sha256) {
  MORTAR_DCHECK(chunk.materials.empty() || chunk.materials.size() == chunk.facet_count());
  const auto header = EncodeChunkHeader(chunk);
  const std::vector<ConstBytes> parts = {
      {header.data(), header.size()},
      {chunk.xyz.data(), chunk.xyz.size() * sizeof(double)},
      {chunk.facets.data(), chunk.facets.size() * sizeof(uint32_t)},
      {chunk.global_ids.data(), chunk.global_ids.size() * sizeof(uint64_t)},
      {chunk.materials.data(), chunk.materials.size() * sizeof(uint16_t)}};
  MORTAR_RETURN_IF_ERROR(WriteNewFile(path, parts));
  if (sha256 != nullptr) *sha256 = Sha256Hex(parts);
  return absl::OkStatus();
}

absl::Status CheckChunkFileSha256(const std::string& path, std::string_view sha256) {
  MORTAR_ASSIGN_OR_RETURN(ReadOnlyFile file, ReadOnlyFile::Open(path));
  Sha256 digest;
  std::vector<uint8_t> block(std::min<uint64_t>(file.size(), uint64_t{8} << 20));
  for (uint64_t at = 0; at < file.size(); at += block.size()) {
    const uint64_t n = std::min<uint64_t>(block.size(), file.size() - at);
    MORTAR_RETURN_IF_ERROR(file.ReadAt(at, block.data(), n));
    digest.Update(block.data(), n);
  }
  return Sha256Mismatch(path, digest.Hex(), sha256);
}

namespace {

// ReadChunkFile without the digest: `sha256`, when given, receives the SHA-256 of the file's bytes
// once they are all read, before the indices and ids are checked.
absl::StatusOr<SceneChunk> ParseChunkFile(const std::string& path, const ReadOnlyFile& file,
                                          std::string* sha256, std::string_view expect) {
  std::array<uint8_t, kChunkHeaderBytes> b{};
  if (file.size() < kChunkHeaderBytes) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": shorter than the 128-byte header"));
  }
  MORTAR_RETURN_IF_ERROR(file.ReadAt(0, b.data(), b.size()));
  if (std::memcmp(b.data(), kChunkMagic, 8) != 0) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": offset 0: wrong magic, not MORTCHNK"));
  }
  uint32_t version, bits;
  uint64_t nv, nf;
  SceneChunk c;
  std::memcpy(&version, b.data() + 8, 4);
  std::memcpy(&bits, b.data() + 12, 4);
  std::memcpy(&c.header, b.data() + 16, 8);
  std::memcpy(&nv, b.data() + 24, 8);
  std::memcpy(&nf, b.data() + 32, 8);
  std::memcpy(c.aabb.data(), b.data() + 40, 48);
  if (version != 1 && version != 2) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": offset 8: version ", version, " (1 or 2 expected)"));
  }
  if (bits > 64 || (bits < 64 && (c.header >> bits) != 0)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": offset 12: header_bits ", bits,
                                                   " with header ", c.header));
  }
  c.header_bits = static_cast<int>(bits);
  uint32_t material_bytes = 0;
  if (version == 2) std::memcpy(&material_bytes, b.data() + 88, 4);
  if (material_bytes != 0 && material_bytes != 2) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": offset 88: material_bytes ", material_bytes, " (0 or 2 expected)"));
  }
  for (size_t at = version == 2 ? 92 : 88; at < kChunkHeaderBytes; ++at) {
    if (b[at] != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": offset ", at, ": reserved bytes are not zero"));
    }
  }
  // Sizes are checked before allocating, so a corrupt count cannot ask for petabytes.
  const unsigned __int128 want = static_cast<unsigned __int128>(nv) * 24 +
                                 static_cast<unsigned __int128>(nf) * (20 + material_bytes) +
                                 kChunkHeaderBytes;
  if (want != file.size()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": file is ", file.size(),
                                                   " bytes, header implies ",
                                                   static_cast<uint64_t>(want)));
  }
  c.xyz.resize(3 * nv);
  c.facets.resize(3 * nf);
  c.global_ids.resize(nf);
  uint64_t at = kChunkHeaderBytes;
  MORTAR_RETURN_IF_ERROR(file.ReadAt(at, c.xyz.data(), 24 * nv));
  at += 24 * nv;
  MORTAR_RETURN_IF_ERROR(file.ReadAt(at, c.facets.data(), 12 * nf));
  const uint64_t facets_at = at;
  at += 12 * nf;
  MORTAR_RETURN_IF_ERROR(file.ReadAt(at, c.global_ids.data(), 8 * nf));
  if (material_bytes == 2) {
    c.materials.resize(nf);
    MORTAR_RETURN_IF_ERROR(file.ReadAt(at + 8 * nf, c.materials.data(), 2 * nf));
  }
  if (sha256 != nullptr) {
    *sha256 = Sha256Hex({{b.data(), b.size()},
                         {c.xyz.data(), c.xyz.size() * sizeof(double)},
                         {c.facets.data(), c.facets.size() * sizeof(uint32_t)},
                         {c.global_ids.data(), c.global_ids.size() * sizeof(uint64_t)},
                         {c.materials.data(), c.materials.size() * sizeof(uint16_t)}});
    MORTAR_RETURN_IF_ERROR(Sha256Mismatch(path, *sha256, expect));
  }
  for (size_t i = 0; i < c.facets.size(); ++i) {
    if (c.facets[i] >= nv) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": offset ", facets_at + 4 * i,
                                                     ": local index ", c.facets[i], " >= ", nv));
    }
  }
  for (size_t i = 1; i < c.global_ids.size(); ++i) {
    if (c.global_ids[i] <= c.global_ids[i - 1]) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": offset ", at + 8 * i, ": global facet ids not ascending"));
    }
  }
  return c;
}

}  // namespace

absl::StatusOr<SceneChunk> ReadChunkFile(const std::string& path, std::string_view sha256) {
  MORTAR_ASSIGN_OR_RETURN(ReadOnlyFile file, ReadOnlyFile::Open(path));
  std::string got;
  absl::StatusOr<SceneChunk> chunk =
      ParseChunkFile(path, file, sha256.empty() ? nullptr : &got, sha256);
  if (!chunk.ok() && !sha256.empty() && got.empty()) {
    // Refused before its bytes were all read (a damaged count, say): a digest that differs says
    // what happened better than the field it made look wrong.
    MORTAR_RETURN_IF_ERROR(CheckChunkFileSha256(path, sha256));
  }
  return chunk;
}

}  // namespace mortar::partition
