// Wavefront OBJ -> MeshData: `v`, `f` and `usemtl` statements; everything else a modeller writes
// (texture coordinates, normals, groups, material libraries, lines, points) is skipped.
// Materials (FORMATS.md §1.1): a file with a `usemtl` gives every facet the id of the material in
// force, ids numbered by first use in facet order, facets before any `usemtl` in `default`; a
// file without one gives none, and is written as mesh version 1.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/status_macros.h"
#include "mesh/convert.h"
#include "mesh/convert_io.h"
#include "mesh/mesh_reader.h"

namespace mortar::mesh {
namespace {

using convert_internal::AppendFan;
using convert_internal::BlockReader;
using convert_internal::IsBlank;
using convert_internal::LineError;
using convert_internal::NextToken;
using convert_internal::ParseDouble;
using convert_internal::ParseInt;
using convert_internal::Quoted;

constexpr absl::string_view kUtf8Bom = "\xEF\xBB\xBF";
// Real OBJ files spend well over this many bytes per vertex and per triangle; reserving that much
// up front spares the big meshes their regrowth copies, and unused capacity is only address space.
constexpr uint64_t kBytesPerElementGuess = 40;

absl::string_view StripTrailingBlanks(absl::string_view s) {
  while (!s.empty() && IsBlank(s.back())) s.remove_suffix(1);
  return s;
}

bool IsComment(absl::string_view line) {
  while (!line.empty() && IsBlank(line.front())) line.remove_prefix(1);
  return !line.empty() && line.front() == '#';
}

bool IsAsciiLetter(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z'); }

// Statements we do not read are skipped when they look like keywords (the OBJ spec has dozens,
// and exporters add their own); anything else means the file is not OBJ text.
bool LooksLikeKeyword(absl::string_view token) {
  if (!IsAsciiLetter(token[0])) return false;
  for (char c : token) {
    if (!IsAsciiLetter(c) && !(c >= '0' && c <= '9') && c != '_') return false;
  }
  return true;
}

class ObjParser {
 public:
  explicit ObjParser(BlockReader reader) : reader_(std::move(reader)) {
    convert_internal::TryReserve(&mesh_.xyz, 3 * (reader_.size() / kBytesPerElementGuess));
    convert_internal::TryReserve(&mesh_.facets, 3 * (reader_.size() / kBytesPerElementGuess));
  }

  absl::StatusOr<MeshData> Run() {
    absl::string_view line;
    while (reader_.NextLine(&line)) {
      line_ = reader_.line_number();
      if (line_ == 1) {
        const std::string encoding = convert_internal::ForeignTextEncoding(line);
        if (!encoding.empty()) {
          return convert_internal::EncodingError(reader_.path(), "OBJ", encoding);
        }
        if (line.substr(0, kUtf8Bom.size()) == kUtf8Bom) line.remove_prefix(kUtf8Bom.size());
      }
      line = StripTrailingBlanks(line);
      // A comment ending in a backslash (a Windows path, say) must not swallow the next line.
      if (!line.empty() && line.back() == '\\' && !IsComment(line)) {
        line = JoinContinuedLines(line);
      }
      MORTAR_RETURN_IF_ERROR(ParseStatement(line));
    }
    MORTAR_RETURN_IF_ERROR(reader_.io_status());
    if (!saw_usemtl_) {
      mesh_.materials.clear();
      mesh_.material_names.clear();
    }
    return std::move(mesh_);
  }

 private:
  // Glues a statement split with trailing backslashes into joined_; errors keep the first line.
  absl::string_view JoinContinuedLines(absl::string_view first) {
    joined_.assign(first.data(), first.size() - 1);
    absl::string_view next;
    bool more = true;
    while (more && reader_.NextLine(&next)) {
      next = StripTrailingBlanks(next);
      more = !next.empty() && next.back() == '\\';
      if (more) next.remove_suffix(1);
      joined_.push_back(' ');
      joined_.append(next.data(), next.size());
    }
    return joined_;
  }

  absl::Status ParseStatement(absl::string_view line) {
    if (const void* hash = std::memchr(line.data(), '#', line.size())) {
      line = line.substr(0, static_cast<size_t>(static_cast<const char*>(hash) - line.data()));
    }
    absl::string_view rest = line;
    absl::string_view keyword = NextToken(&rest);
    if (keyword.empty()) return absl::OkStatus();
    if (keyword == "v") return ParseVertex(rest);
    if (keyword == "f" || keyword == "fo") return ParseFace(rest);
    if (keyword == "usemtl") return ParseUseMaterial(rest);
    if (LooksLikeKeyword(keyword)) return absl::OkStatus();
    return Error(absl::StrCat("unknown statement ", Quoted(keyword)));
  }

  absl::Status ParseVertex(absl::string_view rest) {
    double xyz[3];
    for (int axis = 0; axis < 3; ++axis) {
      absl::string_view token = NextToken(&rest);
      if (token.empty()) {
        return Error(absl::StrCat("vertex has ", axis, " coordinates, 3 needed"));
      }
      if (!ParseDouble(token, &xyz[axis])) {
        return Error(absl::StrCat("malformed number ", Quoted(token), " in vertex"));
      }
      if (!std::isfinite(xyz[axis])) {
        return Error(absl::StrCat("vertex ", mesh_.vertex_count() + 1,
                                  " has a non-finite coordinate ", Quoted(token)));
      }
    }
    // w and vertex colours are ignored, but they must still be numbers.
    for (absl::string_view token = NextToken(&rest); !token.empty(); token = NextToken(&rest)) {
      double ignored;
      if (!ParseDouble(token, &ignored)) {
        return Error(absl::StrCat("malformed number ", Quoted(token), " in vertex"));
      }
    }
    for (int axis = 0; axis < 3; ++axis) mesh_.xyz.push_back(xyz[axis]);
    return absl::OkStatus();
  }

  absl::Status ParseFace(absl::string_view rest) {
    poly_.clear();
    for (absl::string_view token = NextToken(&rest); !token.empty(); token = NextToken(&rest)) {
      uint64_t id = 0;
      MORTAR_RETURN_IF_ERROR(ResolveIndex(token, &id));
      poly_.push_back(id);
    }
    if (poly_.size() < 3) {
      return Error(absl::StrCat("face has ", poly_.size(), " vertices, at least 3 needed"));
    }
    AppendFan(poly_, &mesh_.facets);
    if (material_ < 0) {
      // First use in facet order numbers a material (FORMATS.md §1.1).
      auto [it, added] = ids_.try_emplace(current_, mesh_.material_names.size());
      if (added) {
        if (mesh_.material_names.size() == kMaxMaterials) {
          return Error(absl::StrCat("more than ", kMaxMaterials, " materials"));
        }
        mesh_.material_names.push_back(current_);
      }
      material_ = static_cast<int32_t>(it->second);
    }
    mesh_.materials.resize(mesh_.facet_count(), static_cast<uint16_t>(material_));
    return absl::OkStatus();
  }

  absl::Status ParseUseMaterial(absl::string_view rest) {
    while (!rest.empty() && IsBlank(rest.front())) rest.remove_prefix(1);
    if (rest.empty()) {
      // Exporters write it for "no material": the facets that follow are in `default`, as those
      // before any usemtl are.
      mesh_.warnings.push_back(absl::StrCat(reader_.path(), ":", line_,
                                            ": usemtl without a name: the facets after it are in "
                                            "material 'default'"));
      rest = "default";
    }
    if (const std::optional<uint64_t> bad =
            FirstInvalidUtf8(std::string_view(rest.data(), rest.size()))) {
      return Error(absl::StrCat(
          "material name ", Quoted(rest), " is not UTF-8 (byte ",
          absl::Hex(static_cast<unsigned char>(rest[*bad]), absl::kZeroPad2), " at byte ", *bad + 1,
          " of the name; a Latin-1 or Windows-1252 file? convert it first, e.g. ",
          "iconv -f latin1 -t utf-8)"));
    }
    saw_usemtl_ = true;
    current_.assign(rest.data(), rest.size());
    material_ = -1;  // numbered when a facet first uses it
    return absl::OkStatus();
  }

  // Turns `i`, `i/t`, `i//n` or `i/t/n` into a 0-based vertex id; negative i counts back from
  // the last vertex defined so far.
  absl::Status ResolveIndex(absl::string_view token, uint64_t* id) {
    const void* found = std::memchr(token.data(), '/', token.size());
    const size_t slash = found == nullptr
                             ? absl::string_view::npos
                             : static_cast<size_t>(static_cast<const char*>(found) - token.data());
    int64_t index = 0;
    if (!ParseInt(token.substr(0, slash), &index)) {
      return Error(absl::StrCat("malformed face index ", Quoted(token)));
    }
    if (slash != absl::string_view::npos) {
      absl::string_view refs = token.substr(slash + 1);
      const size_t second = refs.find('/');
      absl::string_view texture = refs.substr(0, second);
      absl::string_view normal =
          second == absl::string_view::npos ? absl::string_view() : refs.substr(second + 1);
      int64_t ignored = 0;
      if ((!texture.empty() && !ParseInt(texture, &ignored)) ||
          (!normal.empty() && !ParseInt(normal, &ignored))) {
        return Error(absl::StrCat("malformed face index ", Quoted(token)));
      }
    }
    const uint64_t defined = mesh_.vertex_count();
    if (index == 0) return Error("face index 0 is invalid (OBJ indices start at 1)");
    // Unsigned negation is exact even for INT64_MIN.
    const uint64_t magnitude =
        index > 0 ? static_cast<uint64_t>(index) : uint64_t{0} - static_cast<uint64_t>(index);
    if (magnitude > defined) {
      return Error(
          absl::StrCat("face index ", index, " out of range (", defined, " vertices defined)"));
    }
    *id = index > 0 ? magnitude - 1 : defined - magnitude;
    return absl::OkStatus();
  }

  absl::Status Error(absl::string_view message) const {
    return LineError(reader_.path(), line_, message);
  }

  BlockReader reader_;
  uint64_t line_ = 0;  // first line of the statement being parsed
  MeshData mesh_;
  std::vector<uint64_t> poly_;  // the current face's vertex ids, reused across faces
  bool saw_usemtl_ = false;
  std::string current_ = "default";  // the material in force
  int32_t material_ = -1;            // its id, or -1 until a facet uses it
  std::unordered_map<std::string, uint64_t> ids_;
  std::string joined_;          // a statement continued over several lines
};

}  // namespace

absl::StatusOr<MeshData> ReadObj(const std::string& path) {
  return convert_internal::RunGuarded(path, [&]() -> absl::StatusOr<MeshData> {
    MORTAR_ASSIGN_OR_RETURN(BlockReader reader, BlockReader::Open(path));
    return ObjParser(std::move(reader)).Run();
  });
}

}  // namespace mortar::mesh
