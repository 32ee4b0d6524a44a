// PLY (ascii, binary little and big endian) -> MeshData. Only vertex x, y, z, the face
// vertex_indices list and a face material_index (or material) are kept; every other element and
// property is decoded just far enough to skip it, which in binary means honouring each list's own
// count. A face material (any integer type; FORMATS.md §1.1) gives every facet of the face the id
// of material_<k>, ids numbered by first use in facet order.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <unordered_map>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/status_macros.h"
#include "mesh/convert.h"
#include "mesh/convert_io.h"
#include "mesh/mesh_format.h"

namespace mortar::mesh {
namespace {

using convert_internal::AppendFan;
using convert_internal::BlockReader;
using convert_internal::LineError;
using convert_internal::NextToken;
using convert_internal::ParseDouble;
using convert_internal::ParseInt;
using convert_internal::ParseUint;
using convert_internal::Quoted;
using convert_internal::StripBlanks;

enum class Scalar { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };
enum class Format { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct ScalarName {
  absl::string_view name;
  Scalar type;
};
// The PLY 1.0 names and the sized aliases later writers use.
constexpr ScalarName kScalarNames[] = {
    {"char", Scalar::kInt8},      {"int8", Scalar::kInt8},       {"uchar", Scalar::kUint8},
    {"uint8", Scalar::kUint8},    {"short", Scalar::kInt16},     {"int16", Scalar::kInt16},
    {"ushort", Scalar::kUint16},  {"uint16", Scalar::kUint16},   {"int", Scalar::kInt32},
    {"int32", Scalar::kInt32},    {"uint", Scalar::kUint32},     {"uint32", Scalar::kUint32},
    {"float", Scalar::kFloat32},  {"float32", Scalar::kFloat32}, {"double", Scalar::kFloat64},
    {"float64", Scalar::kFloat64}};

bool ParseScalar(absl::string_view name, Scalar* type) {
  for (const ScalarName& entry : kScalarNames) {
    if (entry.name == name) {
      *type = entry.type;
      return true;
    }
  }
  return false;
}

uint64_t SizeOf(Scalar type) {
  constexpr uint64_t kSizes[] = {1, 1, 2, 2, 4, 4, 4, 8};  // in the order of enum Scalar
  return kSizes[static_cast<int>(type)];
}

bool IsInteger(Scalar type) { return type != Scalar::kFloat32 && type != Scalar::kFloat64; }

// What the reader does with a property's value: roles 0, 1, 2 are x, y, z.
constexpr int kIgnore = -1;
constexpr int kFaceList = 3;
constexpr int kMaterial = 4;

struct Property {
  std::string name;
  Scalar type = Scalar::kFloat32;  // the value's type, or a list's item type
  bool is_list = false;
  Scalar count_type = Scalar::kUint8;  // lists only
  uint64_t line = 0;
  int role = kIgnore;  // set by PlyReader::Plan
};

struct Element {
  std::string name;
  uint64_t count = 0;
  std::vector<Property> properties;
  uint64_t line = 0;
  bool is_vertex = false;  // set by PlyReader::Plan: the vertex element
  bool is_face = false;    // set by PlyReader::Plan: the face element with its index list
};

struct PlyHeader {
  Format format = Format::kAscii;
  std::vector<Element> elements;
  std::vector<std::string> warnings;  // header lines skipped
};

// Parses a `property` line's tokens after the keyword.
absl::Status ParseProperty(absl::string_view rest, Property* prop, const std::string& path) {
  absl::string_view type = NextToken(&rest);
  auto bad_type = [&](absl::string_view t) {
    return LineError(path, prop->line, absl::StrCat("unknown property type ", Quoted(t)));
  };
  if (type == "list") {
    prop->is_list = true;
    absl::string_view count_type = NextToken(&rest);
    if (!ParseScalar(count_type, &prop->count_type)) return bad_type(count_type);
    if (!IsInteger(prop->count_type)) {
      return LineError(path, prop->line,
                       absl::StrCat("list count type ", Quoted(count_type), " is not an integer"));
    }
    type = NextToken(&rest);
  }
  if (!ParseScalar(type, &prop->type)) return bad_type(type);
  absl::string_view name = NextToken(&rest);
  if (name.empty() || !NextToken(&rest).empty()) {
    return LineError(path, prop->line, "property line must end with exactly one name");
  }
  prop->name = std::string(name);
  return absl::OkStatus();
}

// Reads the header up to and including `end_header`, leaving `reader` at the first data byte.
absl::StatusOr<PlyHeader> ParseHeader(BlockReader& reader) {
  const std::string& path = reader.path();
  absl::string_view line;
  if (!reader.NextLine(&line) || StripBlanks(line) != "ply") {
    MORTAR_RETURN_IF_ERROR(reader.io_status());
    const std::string encoding = convert_internal::ForeignTextEncoding(line);
    if (!encoding.empty()) return convert_internal::EncodingError(path, "a PLY header", encoding);
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not a PLY file (the first line must be 'ply')"));
  }
  PlyHeader header;
  bool have_format = false;
  for (;;) {
    if (!reader.NextLine(&line)) {
      MORTAR_RETURN_IF_ERROR(reader.io_status());
      return LineError(path, reader.line_number(), "PLY header ends without 'end_header'");
    }
    const uint64_t n = reader.line_number();
    absl::string_view rest = line;
    absl::string_view keyword = NextToken(&rest);
    if (keyword.empty() || keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "end_header") break;
    if (keyword == "format") {
      absl::string_view format = NextToken(&rest);
      absl::string_view version = NextToken(&rest);
      double v = 0;
      if (have_format || !ParseDouble(version, &v) || v != 1.0 || !NextToken(&rest).empty()) {
        return LineError(path, n, absl::StrCat("bad format line ", Quoted(line)));
      }
      if (format == "ascii") {
        header.format = Format::kAscii;
      } else if (format == "binary_little_endian") {
        header.format = Format::kBinaryLittleEndian;
      } else if (format == "binary_big_endian") {
        header.format = Format::kBinaryBigEndian;
      } else {
        return LineError(path, n, absl::StrCat("unknown PLY format ", Quoted(format)));
      }
      have_format = true;
    } else if (keyword == "element") {
      Element element;
      element.line = n;
      absl::string_view name = NextToken(&rest);
      absl::string_view count = NextToken(&rest);
      if (name.empty() || !ParseUint(count, &element.count) || !NextToken(&rest).empty()) {
        return LineError(path, n, absl::StrCat("bad element line ", Quoted(line)));
      }
      element.name = std::string(name);
      header.elements.push_back(std::move(element));
    } else if (keyword == "property") {
      if (header.elements.empty()) return LineError(path, n, "property before any element");
      Property prop;
      prop.line = n;
      MORTAR_RETURN_IF_ERROR(ParseProperty(rest, &prop, path));
      header.elements.back().properties.push_back(std::move(prop));
    } else {
      // Old exporters (Blender 2.4x) write a "Created by ..." line without `comment`.
      header.warnings.push_back(
          absl::StrCat(path, ":", n, ": skipped unknown PLY header line ", Quoted(line)));
    }
  }
  if (!have_format) return LineError(path, reader.line_number(), "PLY header has no format line");
  return header;
}

template <typename T>
T Load(const char* p, bool swap) {
  T value;
  if (!swap) {
    std::memcpy(&value, p, sizeof(T));
    return value;
  }
  char bytes[sizeof(T)];
  for (size_t i = 0; i < sizeof(T); ++i) bytes[i] = p[sizeof(T) - 1 - i];
  std::memcpy(&value, bytes, sizeof(T));
  return value;
}

double LoadDouble(const char* p, Scalar type, bool swap) {
  switch (type) {
    case Scalar::kInt8:
      return Load<int8_t>(p, swap);
    case Scalar::kUint8:
      return Load<uint8_t>(p, swap);
    case Scalar::kInt16:
      return Load<int16_t>(p, swap);
    case Scalar::kUint16:
      return Load<uint16_t>(p, swap);
    case Scalar::kInt32:
      return Load<int32_t>(p, swap);
    case Scalar::kUint32:
      return Load<uint32_t>(p, swap);
    case Scalar::kFloat32:
      return Load<float>(p, swap);
    case Scalar::kFloat64:
      return Load<double>(p, swap);
  }
  return 0;
}

// Integer types only (the header parser guarantees it); every PLY integer is exact in a double.
int64_t LoadInt(const char* p, Scalar type, bool swap) {
  return static_cast<int64_t>(LoadDouble(p, type, swap));
}

// The fewest bytes (binary) one instance of `element` can take: lists may be empty.
uint64_t MinInstanceBytes(const Element& element) {
  uint64_t bytes = 0;
  for (const Property& prop : element.properties) {
    bytes += SizeOf(prop.is_list ? prop.count_type : prop.type);
  }
  return bytes;
}

class PlyReader {
 public:
  PlyReader(BlockReader& reader, PlyHeader header)
      : reader_(reader),
        header_(std::move(header)),
        ascii_(header_.format == Format::kAscii),
        swap_(header_.format == Format::kBinaryBigEndian) {}

  absl::StatusOr<MeshData> Run() {
    MORTAR_RETURN_IF_ERROR(Plan());
    for (const Element& element : header_.elements) {
      // An element without properties has nothing to read, however large its count.
      if (element.properties.empty()) continue;
      if (!ascii_ && !element.is_vertex && !element.is_face && !HasList(element)) {
        MORTAR_RETURN_IF_ERROR(SkipFixedSize(element));
        continue;
      }
      Reserve(element);
      for (uint64_t i = 0; i < element.count; ++i) {
        MORTAR_RETURN_IF_ERROR(ascii_ ? ReadAsciiInstance(element, i)
                                      : ReadBinaryInstance(element, i));
      }
    }
    MORTAR_RETURN_IF_ERROR(reader_.io_status());
    return std::move(mesh_);
  }

 private:
  // Finds the vertex and face elements and what each of their properties contributes.
  absl::Status Plan() {
    const Element* vertex = nullptr;
    bool face_seen = false;
    bool face_list = false;
    std::string stray_list;  // a face list in another element than face, for the error
    for (Element& element : header_.elements) {
      std::vector<int> roles;
      const bool is_vertex = element.name == "vertex";
      const bool is_face = element.name == "face";
      if ((is_vertex && vertex != nullptr) || (is_face && face_seen)) {
        return Header(element.line, absl::StrCat("second '", element.name, "' element"));
      }
      if (is_vertex) vertex = &element;
      face_seen = face_seen || is_face;
      for (Property& prop : element.properties) {
        int role = kIgnore;
        if (is_vertex && (prop.name == "x" || prop.name == "y" || prop.name == "z")) {
          role = prop.name[0] - 'x';
        } else if (is_face && (prop.name == "vertex_indices" || prop.name == "vertex_index")) {
          role = kFaceList;
        } else if (is_face && (prop.name == "material_index" || prop.name == "material")) {
          role = kMaterial;
        }
        if (role == kIgnore && !is_face &&
            (prop.name == "vertex_indices" || prop.name == "vertex_index")) {
          stray_list = absl::StrCat(" (its ", prop.name, " list is in element '", element.name,
                                    "', line ", prop.line, ")");
        }
        if (role == kIgnore) continue;
        if (std::find(roles.begin(), roles.end(), role) != roles.end()) {
          return Header(prop.line, absl::StrCat("duplicate property ", prop.name));
        }
        if (role == kMaterial && std::find(roles.begin(), roles.end(), kMaterial) != roles.end()) {
          return Header(prop.line, "face has both material_index and material");
        }
        if (role == kMaterial && (prop.is_list || !IsInteger(prop.type))) {
          return Header(prop.line, absl::StrCat("face property ", prop.name,
                                                " must be a single integer"));
        }
        if (role != kFaceList && prop.is_list) {
          return Header(prop.line, absl::StrCat("vertex property ", prop.name, " is a list"));
        }
        if (role == kFaceList && (!prop.is_list || !IsInteger(prop.type))) {
          return Header(prop.line, absl::StrCat("face property ", prop.name,
                                                " must be a list of an integer type"));
        }
        prop.role = role;
        roles.push_back(role);
      }
      element.is_vertex = is_vertex;
      element.is_face =
          is_face && std::find(roles.begin(), roles.end(), kFaceList) != roles.end();
      has_material_ = has_material_ ||
                      (element.is_face &&
                       std::find(roles.begin(), roles.end(), kMaterial) != roles.end());
      face_list = face_list || element.is_face;
      if (!is_vertex) continue;
      for (int axis = 0; axis < 3; ++axis) {
        if (std::find(roles.begin(), roles.end(), axis) != roles.end()) continue;
        const char name[2] = {static_cast<char>('x' + axis), 0};
        return Header(element.line, absl::StrCat("vertex element has no '", name, "' property"));
      }
    }
    if (vertex == nullptr) return Whole("PLY header has no vertex element");
    if (!face_list) {
      std::string elements;
      for (const Element& e : header_.elements) {
        absl::StrAppend(&elements, elements.empty() ? "" : ", ", e.name, " ", e.count);
      }
      return Whole(
          absl::StrCat("PLY header has no face element with a vertex_indices list "
                       "(elements: ",
                       elements, ")", stray_list.empty() ? ": points without facets" : stray_list));
    }
    vertex_count_ = vertex->count;
    return absl::OkStatus();
  }

  static bool HasList(const Element& element) {
    return std::any_of(element.properties.begin(), element.properties.end(),
                       [](const Property& prop) { return prop.is_list; });
  }

  // Reserves for the element's output, but never more than the rest of the file could hold:
  // a header may claim 2^60 vertices.
  void Reserve(const Element& element) {
    const uint64_t per = ascii_ ? 2 * element.properties.size() : MinInstanceBytes(element);
    const uint64_t count =
        std::min(element.count, reader_.remaining() / std::max<uint64_t>(per, 1));
    if (element.is_vertex) mesh_.xyz.reserve(mesh_.xyz.size() + 3 * count);
    if (element.is_face) mesh_.facets.reserve(mesh_.facets.size() + 3 * count);
  }

  absl::Status SkipFixedSize(const Element& element) {
    const uint64_t stride = MinInstanceBytes(element);  // no lists: every instance is this size
    const uint64_t fit = reader_.remaining() / stride;
    if (element.count <= fit) {
      reader_.Skip(element.count * stride);
      return absl::OkStatus();
    }
    // Name the property that runs past the end, as the instance-by-instance path would.
    reader_.Skip(fit * stride);
    for (const Property& prop : element.properties) {
      if (!reader_.Skip(SizeOf(prop.type))) return Truncated(element, fit, prop, SizeOf(prop.type));
    }
    return Truncated(element, fit, element.properties.back(), stride);
  }

  absl::Status ReadBinaryInstance(const Element& element, uint64_t index) {
    const uint64_t start = reader_.offset();
    for (const Property& prop : element.properties) {
      const int role = prop.role;
      if (!prop.is_list) {
        const uint64_t size = SizeOf(prop.type);
        if (!reader_.Fill(size)) return Truncated(element, index, prop, size);
        if (role == kMaterial) {
          material_ = LoadInt(reader_.data(), prop.type, swap_);
        } else if (role != kIgnore) {
          xyz_[role] = LoadDouble(reader_.data(), prop.type, swap_);
        }
        reader_.Consume(size);
        continue;
      }
      const uint64_t count_size = SizeOf(prop.count_type);
      if (!reader_.Fill(count_size)) return Truncated(element, index, prop, count_size);
      const int64_t count = LoadInt(reader_.data(), prop.count_type, swap_);
      if (count < 0) {
        return At(absl::StrCat("negative list count ", count, " in ", element.name, " ", index,
                               ", property ", prop.name));
      }
      reader_.Consume(count_size);
      const uint64_t item_size = SizeOf(prop.type);
      const uint64_t n = static_cast<uint64_t>(count);
      if (n > reader_.remaining() / item_size) {
        return Truncated(element, index, prop, n * item_size);
      }
      if (role != kFaceList) {
        reader_.Skip(n * item_size);
        continue;
      }
      poly_.clear();
      for (uint64_t k = 0; k < n; ++k) {
        if (!reader_.Fill(item_size)) return Truncated(element, index, prop, item_size);
        MORTAR_RETURN_IF_ERROR(AddCorner(LoadInt(reader_.data(), prop.type, swap_), index));
        reader_.Consume(item_size);
      }
    }
    return FinishInstance(element, index, start);
  }

  absl::Status ReadAsciiInstance(const Element& element, uint64_t index) {
    uint64_t start = 0;  // the line the instance starts on
    absl::string_view token;
    for (size_t p = 0; p < element.properties.size(); ++p) {
      const Property& prop = element.properties[p];
      const int role = prop.role;
      if (!NextAscii(&token)) return EndsEarly(element, index);
      if (p == 0) start = reader_.line_number();
      if (!prop.is_list) {
        if (role == kMaterial) {
          if (!ParseInt(token, &material_)) {
            return At(absl::StrCat("malformed material ", Quoted(token), " in face ", index));
          }
        } else if (role != kIgnore && !ParseDouble(token, &xyz_[role])) {
          return At(absl::StrCat("malformed number ", Quoted(token), " in ", element.name, " ",
                                 index, ", property ", prop.name));
        }
        continue;
      }
      int64_t count = 0;
      if (!ParseInt(token, &count)) {
        return At(absl::StrCat("malformed list count ", Quoted(token), " in ", element.name, " ",
                               index, ", property ", prop.name));
      }
      if (count < 0) {
        return At(absl::StrCat("negative list count ", count, " in ", element.name, " ", index,
                               ", property ", prop.name));
      }
      if (role == kFaceList) poly_.clear();
      for (int64_t k = 0; k < count; ++k) {
        if (!NextAscii(&token)) return EndsEarly(element, index);
        if (role != kFaceList) continue;
        int64_t id = 0;
        if (!ParseInt(token, &id)) {
          return At(absl::StrCat("malformed vertex index ", Quoted(token), " in face ", index));
        }
        MORTAR_RETURN_IF_ERROR(AddCorner(id, index));
      }
    }
    return FinishInstance(element, index, start);
  }

  absl::Status AddCorner(int64_t id, uint64_t face) {
    if (id < 0 || static_cast<uint64_t>(id) >= vertex_count_) {
      return At(absl::StrCat("face ", face, ": vertex index ", id, " out of range (", vertex_count_,
                             " vertices)"));
    }
    poly_.push_back(static_cast<uint64_t>(id));
    return absl::OkStatus();
  }

  // Appends the instance just read to the mesh; `start` is its line (ascii) or offset (binary).
  absl::Status FinishInstance(const Element& element, uint64_t index, uint64_t start) {
    if (element.is_vertex) {
      if (!std::isfinite(xyz_[0]) || !std::isfinite(xyz_[1]) || !std::isfinite(xyz_[2])) {
        return Located(start, absl::StrCat("vertex ", index, " has a non-finite coordinate (",
                                           xyz_[0], ", ", xyz_[1], ", ", xyz_[2], ")"));
      }
      for (int axis = 0; axis < 3; ++axis) mesh_.xyz.push_back(xyz_[axis]);
    } else if (element.is_face) {
      if (poly_.size() < 3) {
        return Located(start, absl::StrCat("face ", index, " has ", poly_.size(),
                                           " vertices, at least 3 needed"));
      }
      AppendFan(poly_, &mesh_.facets);
      if (has_material_) MORTAR_RETURN_IF_ERROR(AddMaterial(index, start));
    }
    return absl::OkStatus();
  }

  // The face's material (its PLY integer k, named material_<k>) for the facets just appended.
  absl::Status AddMaterial(uint64_t face, uint64_t start) {
    if (material_ < 0 || material_ > int64_t{1} << 32) {
      return Located(start, absl::StrCat("face ", face, ": material ", material_,
                                         " is not an index (0 or more)"));
    }
    auto [it, added] = ids_.try_emplace(material_, mesh_.material_names.size());
    if (added) {
      if (mesh_.material_names.size() == kMaxMaterials) {
        return Located(start, absl::StrCat("face ", face, ": more than ", kMaxMaterials,
                                           " materials"));
      }
      mesh_.material_names.push_back(absl::StrCat("material_", material_));
    }
    mesh_.materials.resize(mesh_.facet_count(), static_cast<uint16_t>(it->second));
    return absl::OkStatus();
  }

  // The next whitespace-separated ascii token, across lines; false at the end of the file.
  bool NextAscii(absl::string_view* token) {
    for (;;) {
      *token = NextToken(&line_rest_);
      if (!token->empty()) return true;
      if (!reader_.NextLine(&line_rest_)) return false;
    }
  }

  absl::Status Truncated(const Element& element, uint64_t index, const Property& prop,
                         uint64_t needed) {
    if (!reader_.io_status().ok()) return reader_.io_status();
    return absl::InvalidArgumentError(
        absl::StrCat(reader_.path(), ": truncated binary data at offset ", reader_.offset(), ": ",
                     element.name, " ", index, " of ", element.count, ", property ", prop.name,
                     " needs ", needed, " bytes but ", reader_.remaining(), " remain"));
  }

  absl::Status EndsEarly(const Element& element, uint64_t index) {
    if (!reader_.io_status().ok()) return reader_.io_status();
    return At(absl::StrCat("file ends early in ", element.name, " ", index, " of ", element.count));
  }

  // An error at the reader's current line (ascii) or offset (binary).
  absl::Status At(absl::string_view message) const {
    return Located(ascii_ ? reader_.line_number() : reader_.offset(), message);
  }
  absl::Status Located(uint64_t where, absl::string_view message) const {
    if (ascii_) return LineError(reader_.path(), where, message);
    return absl::InvalidArgumentError(
        absl::StrCat(reader_.path(), ": offset ", where, ": ", message));
  }
  absl::Status Header(uint64_t line, absl::string_view message) const {
    return LineError(reader_.path(), line, message);
  }
  absl::Status Whole(absl::string_view message) const {
    return absl::InvalidArgumentError(absl::StrCat(reader_.path(), ": ", message));
  }

  BlockReader& reader_;
  PlyHeader header_;  // Plan() fills in the roles
  const bool ascii_;
  const bool swap_;            // binary_big_endian on this little-endian host
  uint64_t vertex_count_ = 0;  // from the header, so faces may come before vertices
  MeshData mesh_;
  double xyz_[3] = {0, 0, 0};
  bool has_material_ = false;  // the face element has material_index or material
  int64_t material_ = 0;       // the current face's
  std::unordered_map<int64_t, uint64_t> ids_;  // PLY material -> id by first use
  std::vector<uint64_t> poly_;   // the current face's vertex ids
  absl::string_view line_rest_;  // ascii: the unread part of the current line
};

}  // namespace

absl::StatusOr<MeshData> ReadPly(const std::string& path) {
  return convert_internal::RunGuarded(path, [&]() -> absl::StatusOr<MeshData> {
    MORTAR_ASSIGN_OR_RETURN(BlockReader reader, BlockReader::Open(path));
    MORTAR_ASSIGN_OR_RETURN(PlyHeader header, ParseHeader(reader));
    std::vector<std::string> warnings = std::move(header.warnings);
    MORTAR_ASSIGN_OR_RETURN(MeshData mesh, PlyReader(reader, std::move(header)).Run());
    mesh.warnings.insert(mesh.warnings.begin(), warnings.begin(), warnings.end());
    return mesh;
  });
}

}  // namespace mortar::mesh
