// STL (ascii and binary) -> MeshData. STL stores three private corners per triangle, so corners
// with bit-identical coordinates are welded into shared vertices in order of first appearance.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/status_macros.h"
#include "mesh/convert.h"
#include "mesh/convert_io.h"

namespace mortar::mesh {
namespace {

using convert_internal::AppendFan;
using convert_internal::BlockReader;
using convert_internal::EqualsIgnoreCase;
using convert_internal::LineError;
using convert_internal::NextToken;
using convert_internal::ParseDouble;
using convert_internal::Quoted;

constexpr uint64_t kBinaryHeaderBytes = 84;
constexpr uint64_t kBinaryTriangleBytes = 50;
// How much of the file's start must be plain text for a file beginning "solid" to count as
// ascii: binary exporters often write "solid" into the 80-byte header, never into the triangles.
constexpr uint64_t kTextSniffBytes = 1024;
constexpr absl::string_view kUtf8Bom = "\xEF\xBB\xBF";

// Open-addressing map from a vertex's 24 coordinate bytes to its id; deterministic because ids
// are handed out in order of first appearance, and faster than std::unordered_map.
class VertexWelder {
 public:
  explicit VertexWelder(MeshData* mesh) : mesh_(mesh), slots_(1024, 0) {}

  uint64_t Add(const double xyz[3]) {
    if (2 * (mesh_->vertex_count() + 1) > slots_.size()) Grow();
    const uint64_t mask = slots_.size() - 1;
    for (uint64_t i = Hash(xyz) & mask;; i = (i + 1) & mask) {
      if (slots_[i] == 0) {
        for (int axis = 0; axis < 3; ++axis) mesh_->xyz.push_back(xyz[axis]);
        slots_[i] = mesh_->vertex_count();  // id + 1, so that 0 marks an empty slot
        return slots_[i] - 1;
      }
      if (std::memcmp(&mesh_->xyz[3 * (slots_[i] - 1)], xyz, 3 * sizeof(double)) == 0) {
        return slots_[i] - 1;
      }
    }
  }

 private:
  static uint64_t Hash(const double xyz[3]) {
    uint64_t bits[3];
    std::memcpy(bits, xyz, sizeof(bits));
    uint64_t h = bits[0] * 0x9E3779B97F4A7C15ull;
    h = (h ^ (h >> 29) ^ bits[1]) * 0xBF58476D1CE4E5B9ull;
    h = (h ^ (h >> 31) ^ bits[2]) * 0x94D049BB133111EBull;
    return h ^ (h >> 32);
  }

  void Grow() {
    std::vector<uint64_t> old(slots_.size() * 2, 0);
    old.swap(slots_);
    const uint64_t mask = slots_.size() - 1;
    for (uint64_t id_plus_one : old) {
      if (id_plus_one == 0) continue;
      uint64_t i = Hash(&mesh_->xyz[3 * (id_plus_one - 1)]) & mask;
      while (slots_[i] != 0) i = (i + 1) & mask;
      slots_[i] = id_plus_one;
    }
  }

  MeshData* mesh_;               // the mesh whose vertices are welded; outlives the welder
  std::vector<uint64_t> slots_;  // power-of-two table, at most half full
};

absl::StatusOr<MeshData> ReadBinaryStl(BlockReader& reader, uint64_t count) {
  MeshData mesh;
  VertexWelder welder(&mesh);
  // The count is backed by the file size, so this is at most ~half the file; a closed surface has
  // about half as many vertices as triangles.
  mesh.facets.reserve(3 * count);
  convert_internal::TryReserve(&mesh.xyz, 3 * (count / 2 + 3));
  reader.Consume(kBinaryHeaderBytes);
  for (uint64_t t = 0; t < count; ++t) {
    if (!reader.Fill(kBinaryTriangleBytes)) {
      if (!reader.io_status().ok()) return reader.io_status();
      return absl::InvalidArgumentError(absl::StrCat(reader.path(), ": offset ", reader.offset(),
                                                     ": file ends inside triangle ", t));
    }
    const char* p = reader.data() + 12;  // skip the stored normal: geometry is authoritative
    for (int corner = 0; corner < 3; ++corner) {
      float f[3];
      std::memcpy(f, p + 12 * corner, sizeof(f));
      const double xyz[3] = {f[0], f[1], f[2]};
      if (!std::isfinite(xyz[0]) || !std::isfinite(xyz[1]) || !std::isfinite(xyz[2])) {
        return absl::InvalidArgumentError(
            absl::StrCat(reader.path(), ": offset ", reader.offset() + 12 + 12 * corner,
                         ": vertex ", corner, " of triangle ", t, " has a non-finite coordinate (",
                         xyz[0], ", ", xyz[1], ", ", xyz[2], ")"));
      }
      mesh.facets.push_back(welder.Add(xyz));
    }
    reader.Consume(kBinaryTriangleBytes);
  }
  return mesh;
}

class AsciiStlParser {
 public:
  explicit AsciiStlParser(BlockReader& reader) : reader_(reader), welder_(&mesh_) {}

  absl::StatusOr<MeshData> Run() {
    absl::string_view line;
    while (reader_.NextLine(&line)) {
      if (reader_.line_number() == 1 && line.substr(0, kUtf8Bom.size()) == kUtf8Bom) {
        line.remove_prefix(kUtf8Bom.size());
      }
      MORTAR_RETURN_IF_ERROR(ParseLine(line));
    }
    MORTAR_RETURN_IF_ERROR(reader_.io_status());
    if (state_ == State::kSolid) return Error("file ends inside a solid (no 'endsolid')");
    if (state_ != State::kOutside) return Error(absl::StrCat("file ends inside facet ", facet_));
    if (!seen_solid_) return Error("no 'solid' in the file");
    return std::move(mesh_);
  }

 private:
  enum class State { kOutside, kSolid, kFacet, kLoop, kEndFacet };

  absl::Status ParseLine(absl::string_view line) {
    absl::string_view rest = line;
    absl::string_view keyword = NextToken(&rest);
    if (keyword.empty()) return absl::OkStatus();
    switch (state_) {
      case State::kOutside:
        if (!EqualsIgnoreCase(keyword, "solid")) return Unexpected(keyword, "'solid'");
        seen_solid_ = true;
        state_ = State::kSolid;
        return absl::OkStatus();
      case State::kSolid:
        if (EqualsIgnoreCase(keyword, "endsolid")) {
          state_ = State::kOutside;
        } else if (EqualsIgnoreCase(keyword, "facet")) {
          state_ = State::kFacet;  // the stored normal is ignored: geometry is authoritative
        } else {
          return Unexpected(keyword, "'facet' or 'endsolid'");
        }
        return absl::OkStatus();
      case State::kFacet:
        if (!EqualsIgnoreCase(keyword, "outer") || !EqualsIgnoreCase(NextToken(&rest), "loop")) {
          return Unexpected(keyword, "'outer loop'");
        }
        poly_.clear();
        state_ = State::kLoop;
        return absl::OkStatus();
      case State::kLoop:
        if (EqualsIgnoreCase(keyword, "vertex")) return ParseVertex(rest);
        if (!EqualsIgnoreCase(keyword, "endloop"))
          return Unexpected(keyword, "'vertex' or 'endloop'");
        if (poly_.size() < 3) {
          return Error(absl::StrCat("facet ", facet_, " has ", poly_.size(),
                                    " vertices, at least 3 needed"));
        }
        AppendFan(poly_, &mesh_.facets);
        state_ = State::kEndFacet;
        return absl::OkStatus();
      case State::kEndFacet:
        if (!EqualsIgnoreCase(keyword, "endfacet")) return Unexpected(keyword, "'endfacet'");
        ++facet_;
        state_ = State::kSolid;
        return absl::OkStatus();
    }
    return absl::OkStatus();
  }

  absl::Status ParseVertex(absl::string_view rest) {
    double xyz[3];
    for (int axis = 0; axis < 3; ++axis) {
      absl::string_view token = NextToken(&rest);
      if (token.empty()) return Error(absl::StrCat("vertex has ", axis, " coordinates, 3 needed"));
      if (!ParseDouble(token, &xyz[axis])) {
        return Error(absl::StrCat("malformed number ", Quoted(token), " in vertex"));
      }
      if (!std::isfinite(xyz[axis])) {
        return Error(absl::StrCat("vertex ", poly_.size(), " of facet ", facet_,
                                  " has a non-finite coordinate ", Quoted(token)));
      }
    }
    poly_.push_back(welder_.Add(xyz));
    return absl::OkStatus();
  }

  absl::Status Unexpected(absl::string_view keyword, absl::string_view expected) const {
    return Error(absl::StrCat("expected ", expected, ", found ", Quoted(keyword)));
  }

  absl::Status Error(absl::string_view message) const {
    return LineError(reader_.path(), reader_.line_number(), message);
  }

  BlockReader& reader_;
  MeshData mesh_;
  VertexWelder welder_;  // points into mesh_
  State state_ = State::kOutside;
  bool seen_solid_ = false;
  uint64_t facet_ = 0;          // 0-based number of the facet being read
  std::vector<uint64_t> poly_;  // the current facet's welded vertex ids
};

// True when the file's start reads as an ascii STL: "solid" (after an optional BOM and blanks)
// and no control bytes, which binary triangle data is all but certain to contain.
bool LooksLikeAsciiStl(const char* data, uint64_t n) {
  absl::string_view text(data, n);
  if (text.substr(0, kUtf8Bom.size()) == kUtf8Bom) text.remove_prefix(kUtf8Bom.size());
  while (!text.empty() && (text.front() == ' ' || text.front() == '\t' || text.front() == '\r' ||
                           text.front() == '\n')) {
    text.remove_prefix(1);
  }
  if (text.size() < 5 || !EqualsIgnoreCase(text.substr(0, 5), "solid")) return false;
  for (char ch : text) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (c < 0x20 && c != '\t' && c != '\n' && c != '\r' && c != '\f' && c != '\v') return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<MeshData> ReadStl(const std::string& path) {
  return convert_internal::RunGuarded(path, [&]() -> absl::StatusOr<MeshData> {
    MORTAR_ASSIGN_OR_RETURN(BlockReader reader, BlockReader::Open(path));
    const uint64_t size = reader.size();
    if (size == 0) return absl::InvalidArgumentError(absl::StrCat(path, ": empty file"));
    // Decide by size first: a binary file's size is fixed by its count, whatever its header says.
    uint64_t count = 0;
    if (reader.Fill(kBinaryHeaderBytes)) {
      uint32_t count32 = 0;
      std::memcpy(&count32, reader.data() + 80, sizeof(count32));
      count = count32;
      if (size == kBinaryHeaderBytes + kBinaryTriangleBytes * count) {
        return ReadBinaryStl(reader, count);
      }
    }
    reader.Fill(std::min(size, kTextSniffBytes));
    MORTAR_RETURN_IF_ERROR(reader.io_status());
    if (LooksLikeAsciiStl(reader.data(), std::min(size, kTextSniffBytes))) {
      return AsciiStlParser(reader).Run();
    }
    // Not binary by its size: text in another encoding is named as such.
    const std::string encoding = convert_internal::ForeignTextEncoding(
        absl::string_view(reader.data(), std::min(size, kTextSniffBytes)));
    if (!encoding.empty()) return convert_internal::EncodingError(path, "ascii STL", encoding);
    if (size < kBinaryHeaderBytes) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": not an STL file: ", size,
          " bytes, too short for a binary STL (84-byte header) and not ascii ('solid ...')"));
    }
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": binary STL size mismatch: header says ", count,
        " triangles, so the file should be ", kBinaryHeaderBytes + kBinaryTriangleBytes * count,
        " bytes (84 + 50 x ", count, "), but it is ", size, " bytes"));
  });
}

}  // namespace mortar::mesh
