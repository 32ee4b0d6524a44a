#include "tests/common/chunk_conformance.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include <openssl/evp.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mortar::testing {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

absl::Status Fail(const std::string& what) { return absl::FailedPreconditionError(what); }

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

template <typename T>
T Le(const std::string& bytes, size_t at) {
  T v;
  std::memcpy(&v, bytes.data() + at, sizeof(T));
  return v;
}

struct Mesh {
  std::vector<double> xyz;        // 3 per vertex
  std::vector<uint64_t> facets;   // 3 per facet
  std::vector<uint16_t> materials;  // per facet (version 2), or empty
  std::vector<std::string> names;
  uint64_t bytes = 0;
};

absl::StatusOr<Mesh> ReadMesh(const std::string& path) {
  const std::string b = Slurp(path);
  if (b.size() < 64 || b.compare(0, 8, "MORTMESH") != 0) return Fail(path + ": not a MORTMESH file");
  const auto version = Le<uint32_t>(b, 8), ib = Le<uint32_t>(b, 12);
  const auto nv = Le<uint64_t>(b, 16), nf = Le<uint64_t>(b, 24);
  if ((version != 1 && version != 2) || (ib != 4 && ib != 8)) {
    return Fail(absl::StrCat(path, ": version ", version, ", index_bytes ", ib,
                             " (this checker reads versions 1 and 2)"));
  }
  const uint32_t mb = version == 2 ? Le<uint32_t>(b, 32) : 0;
  const uint64_t names_bytes = version == 2 ? Le<uint64_t>(b, 40) : 0;
  for (size_t i = version == 2 ? 36 : 32; i < 64; ++i) {
    if (version == 2 && i >= 40 && i < 48) continue;
    if (b[i] != 0) return Fail(absl::StrCat(path, ": reserved header byte ", i, " is not zero"));
  }
  if ((mb != 0 && mb != 2) || nv > b.size() / 24 || nf > b.size() / (3 * ib) ||
      names_bytes > b.size() ||
      b.size() != 64 + 24 * nv + (3 * ib + mb) * nf + names_bytes) {
    return Fail(absl::StrCat(path, ": ", b.size(), " bytes for ", nv, " vertices and ", nf,
                             " facets"));
  }
  Mesh m;
  m.bytes = b.size();
  m.xyz.resize(3 * nv);
  if (nv > 0) std::memcpy(m.xyz.data(), b.data() + 64, 24 * nv);  // memcpy(nullptr, ...) is UB
  m.facets.resize(3 * nf);
  const size_t at = 64 + 24 * nv;
  for (uint64_t i = 0; i < 3 * nf; ++i) {
    m.facets[i] = ib == 4 ? Le<uint32_t>(b, at + 4 * i) : Le<uint64_t>(b, at + 8 * i);
    if (m.facets[i] >= nv) {
      return Fail(absl::StrCat(path, ": facet ", i / 3, " index ", m.facets[i], " >= ", nv));
    }
  }
  const size_t materials_at = at + 3 * ib * nf;
  if (mb == 2) {
    m.materials.resize(nf);
    std::memcpy(m.materials.data(), b.data() + materials_at, 2 * nf);
  }
  const std::string names = b.substr(materials_at + mb * nf);
  for (size_t begin = 0; begin < names.size();) {
    const size_t end = names.find('\n', begin);
    if (end == std::string::npos) return Fail(path + ": material names not newline-terminated");
    m.names.push_back(names.substr(begin, end - begin));
    begin = end + 1;
  }
  for (uint64_t f = 0; f < m.materials.size(); ++f) {
    if (m.materials[f] >= m.names.size()) {
      return Fail(absl::StrCat(path, ": facet ", f, " material ", m.materials[f], " has no name"));
    }
  }
  return m;
}

// FORMATS.md §2: the b-bit Morton header of a centroid (b <= 64).
uint64_t MortonHeader(const double c[3], const double lo[3], const double hi[3], int b) {
  uint64_t ints[2];
  for (int a = 0; a < 2; ++a) {
    const double ext = hi[a] - lo[a];
    const double xn = ext == 0 ? 0.0 : (c[a] - lo[a]) / ext;
    const double xi = std::min(std::floor(xn * 0x1p42), 0x1p42 - 1);
    ints[a] = static_cast<uint64_t>(xi);
  }
  uint64_t h = 0;
  for (int k = 0; k < b; ++k) {
    const uint64_t bit = (ints[k % 2] >> (41 - k / 2)) & 1;
    h |= bit << (b - 1 - k);
  }
  return h;
}

// Version 1: chunk-<h>.mchunk; version 2: chunk-<b>-<h>.mchunk (FORMATS.md §3, §3.1).
std::string ChunkName(uint64_t header, int bits, int version) {
  const int digits = std::max(1, (bits + 3) / 4);
  return version == 1 ? absl::StrFormat("chunk-%0*x.mchunk", digits, header)
                      : absl::StrFormat("chunk-%d-%0*x.mchunk", bits, digits, header);
}

std::string Sha256(const std::string& bytes) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(bytes.data(), bytes.size(), digest, &len, EVP_sha256(), nullptr);
  std::string out;
  for (unsigned int i = 0; i < len; ++i) out += absl::StrFormat("%02x", digest[i]);
  return out;
}

// Where a cell of `bits` bits and prefix `h` starts on the 64-bit curve, and how long it is.
unsigned __int128 CellStart(uint64_t h, int bits) {
  return bits == 0 ? 0 : static_cast<unsigned __int128>(h) << (64 - bits);
}
unsigned __int128 CellLength(int bits) { return static_cast<unsigned __int128>(1) << (64 - bits); }

bool ExactBox(const json& j, const double box[6]) {
  if (!j.is_array() || j.size() != 6) return false;
  for (int k = 0; k < 6; ++k) {
    if (!j[k].is_number() || j[k].get<double>() != box[k]) return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<ChunkConformance> CheckChunkDirectory(const std::string& mesh_path,
                                                     const std::string& dir,
                                                     std::optional<uint64_t> min_facets) {
  absl::StatusOr<Mesh> read = ReadMesh(mesh_path);
  if (!read.ok()) return read.status();
  const Mesh& mesh = *read;
  const uint64_t nv = mesh.xyz.size() / 3, nf = mesh.facets.size() / 3;
  json man;
  try {
    man = json::parse(Slurp(dir + "/manifest.json"));
  } catch (const std::exception& e) {
    return Fail(absl::StrCat(dir, "/manifest.json: ", e.what()));
  }
  ChunkConformance out;
  out.facets = nf;
  try {
    if (man.at("format") != "mortar-chunks" || (man.at("version") != 1 && man.at("version") != 2)) {
      return Fail(absl::StrCat("manifest format ", man.at("format").dump(), " version ",
                               man.at("version").dump(), " (this checker reads versions 1, 2)"));
    }
    const int version = man.at("version");
    const uint64_t max_facets = version == 2 ? man.at("max_facets_per_chunk").get<uint64_t>() : 0;
    const uint32_t material_bytes = version == 2 ? man.at("material_bytes").get<uint32_t>() : 0;
    if (material_bytes != (mesh.materials.empty() ? 0u : 2u)) {
      return Fail(absl::StrCat("manifest material_bytes ", material_bytes, " for a mesh ",
                               mesh.materials.empty() ? "without" : "with", " materials"));
    }
    if (version == 2 && man.at("materials").get<std::vector<std::string>>() !=
                            (mesh.materials.empty() ? std::vector<std::string>() : mesh.names)) {
      return Fail("manifest materials " + man.at("materials").dump() + " are not the mesh's");
    }
    const json& mj = man.at("mesh");
    if (mj.at("facet_count") != nf || mj.at("vertex_count") != nv || mj.at("bytes") != mesh.bytes) {
      return Fail(absl::StrCat("manifest mesh ", mj.dump(), " does not describe ", mesh_path));
    }
    const uint64_t m = min_facets.value_or(man.at("min_facets_per_chunk").get<uint64_t>());
    const int n = man.at("header_bits");
    const int want_n =
        nf <= m ? 0
                : std::min(84, static_cast<int>(std::ceil(std::log2(double(nf) / double(m)))));
    if (n != want_n) {
      return Fail(absl::StrCat("header_bits ", n, ", expected ceil(log2(", nf, "/", m, ")) = ",
                               want_n));
    }
    if (n > 64) return Fail(absl::StrCat("header_bits ", n, " do not fit a u64 header"));
    out.header_bits = n;
    const int ranks = man.at("ranks");
    if (ranks < 1) return Fail(absl::StrCat("manifest ranks ", ranks));
    out.facets_per_rank.assign(ranks, 0);

    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string name = e.path().filename().string();
      if (name.ends_with(".mchunk")) files.push_back(name);
    }
    std::sort(files.begin(), files.end());
    std::map<std::string, const json*> listed;
    for (const json& c : man.at("chunks")) listed[c.at("file").get<std::string>()] = &c;
    if (listed.size() != man.at("chunks").size()) return Fail("a chunk file is listed twice");
    std::vector<std::string> listed_names;
    for (const auto& [name, entry] : listed) listed_names.push_back(name);
    if (listed_names != files) {
      return Fail(absl::StrCat(files.size(), " chunk files but ", listed_names.size(),
                               " manifest entries, or their names differ"));
    }
    if (nf == 0) return out;

    // The box of the vertices facets use, and every facet's centroid.
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    std::vector<uint8_t> used(nv, 0);
    for (uint64_t v : mesh.facets) used[v] = 1;
    for (uint64_t v = 0; v < nv; ++v) {
      if (!used[v]) continue;
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], mesh.xyz[3 * v + a]);
        hi[a] = std::max(hi[a], mesh.xyz[3 * v + a]);
      }
    }
    const double bbox[6] = {lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]};
    if (!ExactBox(man.at("bbox"), bbox)) {
      return Fail(absl::StrCat("manifest bbox ", man.at("bbox").dump(),
                               " is not the exact box of the used vertices"));
    }
    auto centroid = [&](uint64_t f, double c[3]) {
      const uint64_t* id = mesh.facets.data() + 3 * f;
      for (int a = 0; a < 3; ++a) {
        c[a] = (mesh.xyz[3 * id[0] + a] + mesh.xyz[3 * id[1] + a] + mesh.xyz[3 * id[2] + a]) / 3.0;
      }
    };

    std::vector<uint32_t> seen(nf, 0);
    struct OnCurve {
      unsigned __int128 start;
      int bits;
      uint64_t header, facets;
      int rank;
    };
    std::vector<OnCurve> curve;
    for (const std::string& name : files) {
      const std::string b = Slurp(dir + "/" + name);
      const std::string where = dir + "/" + name;
      if (b.size() < 128 || b.compare(0, 8, "MORTCHNK") != 0) return Fail(where + ": bad magic");
      const auto file_version = Le<uint32_t>(b, 8);
      const int bits = static_cast<int>(Le<uint32_t>(b, 12));
      const auto header = Le<uint64_t>(b, 16), cnv = Le<uint64_t>(b, 24), cnf = Le<uint64_t>(b, 32);
      if (static_cast<int>(file_version) != version ||
          (version == 1 ? bits != n : (bits < n || bits > 64))) {
        return Fail(absl::StrCat(where, ": version ", file_version, ", header_bits ", bits,
                                 " in a version ", version, " directory of base ", n, " bits"));
      }
      if (bits < 64 && (header >> bits) != 0) {
        return Fail(absl::StrCat(where, ": header ", header, " has more than ", bits, " bits"));
      }
      const uint32_t chunk_material_bytes = version == 2 ? Le<uint32_t>(b, 88) : 0;
      if (chunk_material_bytes != material_bytes) {
        return Fail(absl::StrCat(where, ": material_bytes ", chunk_material_bytes,
                                 ", the manifest's ", material_bytes));
      }
      for (size_t i = version == 2 ? 92 : 88; i < 128; ++i) {
        if (b[i] != 0) return Fail(absl::StrCat(where, ": reserved byte ", i, " is not zero"));
      }
      const uint64_t per_facet = 20 + chunk_material_bytes;
      if (cnv > b.size() / 24 || cnf > b.size() / per_facet ||
          b.size() != 128 + 24 * cnv + per_facet * cnf) {
        return Fail(absl::StrCat(where, ": ", b.size(), " bytes for ", cnv, " vertices and ", cnf,
                                 " facets"));
      }
      if (cnf == 0) return Fail(where + ": an empty chunk was written");
      if (name != ChunkName(header, bits, version)) {
        return Fail(absl::StrCat(where, ": the name does not match header ", header, " (want ",
                                 ChunkName(header, bits, version), ")"));
      }
      const json& entry = *listed.at(name);
      if (entry.at("header") != header || entry.at("facet_count") != cnf ||
          entry.at("vertex_count") != cnv ||
          (version == 2 && entry.at("header_bits") != bits)) {
        return Fail(where + ": manifest entry " + entry.dump() + " disagrees with the file");
      }
      const int rank = entry.at("rank");
      if (rank < 0 || rank >= ranks) return Fail(absl::StrCat(where, ": rank ", rank));
      std::vector<double> cv(3 * cnv);
      std::memcpy(cv.data(), b.data() + 128, 24 * cnv);
      const size_t facets_at = 128 + 24 * cnv, ids_at = facets_at + 12 * cnf;
      std::vector<uint64_t> gid(cnf);
      std::memcpy(gid.data(), b.data() + ids_at, 8 * cnf);
      for (uint64_t i = 0; i < cnf && chunk_material_bytes == 2; ++i) {
        const auto material = Le<uint16_t>(b, ids_at + 8 * cnf + 2 * i);
        if (gid[i] < nf && material != mesh.materials[gid[i]]) {
          return Fail(absl::StrCat(where, ": local facet ", i, " (facet ", gid[i], ") material ",
                                   material, ", the mesh's ", mesh.materials[gid[i]]));
        }
      }
      // Local vertices: the sorted unique vertices of the chunk's facets, exact copies.
      std::vector<uint64_t> want_vertices;
      for (uint64_t i = 0; i < cnf; ++i) {
        if (gid[i] >= nf) return Fail(absl::StrCat(where, ": global id ", gid[i], " >= ", nf));
        if (i > 0 && gid[i] <= gid[i - 1]) {
          return Fail(absl::StrCat(where, ": global ids not strictly ascending at ", i));
        }
        for (int k = 0; k < 3; ++k) want_vertices.push_back(mesh.facets[3 * gid[i] + k]);
      }
      std::sort(want_vertices.begin(), want_vertices.end());
      want_vertices.erase(std::unique(want_vertices.begin(), want_vertices.end()),
                          want_vertices.end());
      if (want_vertices.size() != cnv) {
        return Fail(absl::StrCat(where, ": ", cnv, " local vertices, but its facets use ",
                                 want_vertices.size()));
      }
      double box[6] = {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
      for (uint64_t v = 0; v < cnv; ++v) {
        if (std::memcmp(&cv[3 * v], &mesh.xyz[3 * want_vertices[v]], 24) != 0) {
          return Fail(absl::StrCat(where, ": local vertex ", v, " is not mesh vertex ",
                                   want_vertices[v], " (sorted, unique, exact copies)"));
        }
        for (int a = 0; a < 3; ++a) {
          box[a] = std::min(box[a], cv[3 * v + a]);
          box[a + 3] = std::max(box[a + 3], cv[3 * v + a]);
        }
      }
      double file_box[6];
      std::memcpy(file_box, b.data() + 40, 48);
      if (std::memcmp(file_box, box, 48) != 0 || !ExactBox(entry.at("aabb"), box)) {
        return Fail(where + ": the AABB does not bound its facets exactly");
      }
      for (uint64_t i = 0; i < cnf; ++i) {
        const uint64_t f = gid[i];
        for (int k = 0; k < 3; ++k) {
          const auto local = Le<uint32_t>(b, facets_at + 12 * i + 4 * k);
          if (local >= cnv || want_vertices[local] != mesh.facets[3 * f + k]) {
            return Fail(absl::StrCat(where, ": local facet ", i, " (facet ", f, ") vertex ", k,
                                     " is not the mesh's"));
          }
        }
        double c[3];
        centroid(f, c);
        if (MortonHeader(c, lo, hi, bits) != header) {
          bool near = false;
          for (double d : {-1e-12, 1e-12}) {
            for (int a = 0; a < 2 && !near; ++a) {
              double c2[3] = {c[0], c[1], c[2]};
              c2[a] += d * (hi[a] - lo[a]);
              near = MortonHeader(c2, lo, hi, bits) == header;
            }
          }
          if (!near) {
            return Fail(absl::StrCat(where, ": facet ", f, " has Morton header ",
                                     MortonHeader(c, lo, hi, bits), " at ", bits, " bits, not ",
                                     header));
          }
          ++out.boundary_tolerated;
        }
        ++seen[f];
      }
      out.facets_per_rank[rank] += cnf;
      // Last, so that a damaged field is named above rather than as a checksum mismatch.
      if (version == 2 && entry.at("sha256") != Sha256(b)) {
        return Fail(absl::StrCat(where, ": SHA-256 ", Sha256(b), ", the manifest says ",
                                 entry.at("sha256").dump()));
      }
      curve.push_back({CellStart(header, bits), bits, header, cnf, rank});
      ++out.chunks;
    }
    for (uint64_t f = 0; f < nf; ++f) {
      if (seen[f] != 1) return Fail(absl::StrCat("facet ", f, " is in ", seen[f], " chunks"));
    }
    std::sort(curve.begin(), curve.end(),
              [](const OnCurve& a, const OnCurve& b) { return a.start < b.start; });
    const json& listed_order = man.at("chunks");  // version 2: the curve's order
    for (size_t i = 0; i < curve.size(); ++i) {
      if (version == 2 && (listed_order[i].at("header") != curve[i].header ||
                           listed_order[i].at("header_bits") != curve[i].bits)) {
        return Fail(absl::StrCat("manifest chunk ", i, " is not in curve order"));
      }
      if (i > 0 && curve[i].rank < curve[i - 1].rank) {
        return Fail(absl::StrCat("ranks do not hold contiguous runs along the curve: header ",
                                 curve[i].header, " is on rank ", curve[i].rank, " after rank ",
                                 curve[i - 1].rank));
      }
      if (i > 0 && curve[i - 1].start + CellLength(curve[i - 1].bits) > curve[i].start) {
        return Fail(absl::StrCat("cells overlap: header ", curve[i - 1].header, " (",
                                 curve[i - 1].bits, " bits) and ", curve[i].header, " (",
                                 curve[i].bits, " bits)"));
      }
      // FORMATS.md §2.1: a cell above M has split (unless it reached 64 bits), and a split cell's
      // parent held more than M facets.
      if (max_facets > 0 && curve[i].facets > max_facets && curve[i].bits + 2 <= 64) {
        return Fail(absl::StrCat("chunk ", curve[i].header, " (", curve[i].bits, " bits) holds ",
                                 curve[i].facets, " facets, above M = ", max_facets,
                                 ", and did not split"));
      }
      if (curve[i].bits > n) {
        const unsigned __int128 parent = CellStart(curve[i].header >> 2, curve[i].bits - 2);
        const unsigned __int128 end = parent + CellLength(curve[i].bits - 2);
        uint64_t in_parent = 0;
        for (const OnCurve& o : curve) {
          if (o.start >= parent && o.start < end) in_parent += o.facets;
        }
        if (in_parent <= max_facets) {
          return Fail(absl::StrCat("chunk ", curve[i].header, " (", curve[i].bits,
                                   " bits): its parent holds ", in_parent,
                                   " facets, not above M = ", max_facets, ", yet split"));
        }
      }
    }
  } catch (const json::exception& e) {
    return Fail(absl::StrCat(dir, "/manifest.json: ", e.what()));
  }
  return out;
}

std::optional<std::string> IndependentCheckerMissing() {
  const std::string script = SharedDir() + "/tools/check_chunks.py";
  std::error_code ec;
  if (!fs::exists(script, ec)) {
    return script + " is not here (a clone has no ../shared beside it); the repository's own "
                    "CheckChunkDirectory still holds the output to FORMATS.md";
  }
  if (!fs::exists(Python(), ec)) return Python() + " is not installed";
  return std::nullopt;
}

CommandResult RunIndependentChecker(const std::string& mesh_path, const std::string& dir) {
  return RunCommand({Python(), SharedDir() + "/tools/check_chunks.py", mesh_path, dir}, 300);
}

void ExpectChunksConform(const std::string& mesh_path, const std::string& dir) {
  const absl::StatusOr<ChunkConformance> own = CheckChunkDirectory(mesh_path, dir);
  EXPECT_TRUE(own.ok()) << dir << ": " << own.status();
  if (const auto why = IndependentCheckerMissing()) {
    std::cerr << "note: check_chunks.py not run: " << *why << "\n";
    return;
  }
  const CommandResult r = RunIndependentChecker(mesh_path, dir);
  EXPECT_EQ(r.exit_code, 0) << "check_chunks.py " << mesh_path << " " << dir << ":\n" << r.output;
}

}  // namespace mortar::testing
