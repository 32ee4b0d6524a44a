#include "mesh/mesh_validate.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "mesh/mesh_reader.h"

namespace mortar::mesh {
namespace {

// Vertices or facets per read: 6 MiB buffers, so memory stays flat whatever the file's size.
constexpr uint64_t kBlock = uint64_t{1} << 18;

// A read-only mapping of a whole file, for the random vertex reads degenerate-facet counting
// needs; its pages are the kernel's page cache, not this process's heap.
class MappedFile {
 public:
  MappedFile(const std::string& path, uint64_t bytes) : bytes_(bytes) {
    if (bytes == 0) return;
    int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return;
    void* p = ::mmap(nullptr, bytes, PROT_READ, MAP_SHARED, fd, 0);
    ::close(fd);
    if (p != MAP_FAILED) data_ = static_cast<const uint8_t*>(p);
  }
  ~MappedFile() {
    if (data_) ::munmap(const_cast<uint8_t*>(data_), bytes_);
  }
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  const uint8_t* data() const { return data_; }

 private:
  const uint8_t* data_ = nullptr;
  uint64_t bytes_;
};

class Progress {
 public:
  Progress(const std::function<void(double)>& callback, uint64_t total)
      : callback_(callback), total_(total) {}
  void Advance(uint64_t items) {
    done_ += items;
    if (callback_ && total_ > 0)
      callback_(static_cast<double>(done_) / static_cast<double>(total_));
  }

 private:
  const std::function<void(double)>& callback_;
  uint64_t total_;
  uint64_t done_ = 0;
};

absl::Status CheckVertices(const MeshFile& mesh, MeshStats& stats, Progress& progress) {
  const MeshHeader& h = mesh.header();
  std::vector<double> xyz(3 * std::min(kBlock, std::max<uint64_t>(h.vertex_count, 1)));
  for (uint64_t first = 0; first < h.vertex_count; first += kBlock) {
    const uint64_t n = std::min(kBlock, h.vertex_count - first);
    MORTAR_RETURN_IF_ERROR(mesh.ReadVertices(first, n, xyz.data()));
    bool finite = true;
    for (uint64_t i = 0; i < 3 * n; ++i) finite &= std::isfinite(xyz[i]);
    if (!finite) {
      // Rare: only then find which coordinate, to name it.
      for (uint64_t i = 0; i < 3 * n; ++i) {
        if (std::isfinite(xyz[i])) continue;
        const uint64_t v = first + i / 3;
        return absl::InvalidArgumentError(
            absl::StrCat(mesh.path(), ": offset ", h.VertexOffset(v) + 8 * (i % 3), ": vertex ", v,
                         " coordinate ", std::string(1, "xyz"[i % 3]), " is ", xyz[i]));
      }
    }
    for (uint64_t i = 0; i < n; ++i) stats.bbox.Add(&xyz[3 * i]);
    progress.Advance(n);
  }
  return absl::OkStatus();
}

// Twice the facet's area squared is |(b-a) x (c-a)|²; zero exactly when the facet is degenerate.
bool IsDegenerate(const double* a, const double* b, const double* c) {
  const double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  const double e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
  const double nx = e1[1] * e2[2] - e1[2] * e2[1];
  const double ny = e1[2] * e2[0] - e1[0] * e2[2];
  const double nz = e1[0] * e2[1] - e1[1] * e2[0];
  return nx == 0 && ny == 0 && nz == 0;
}

absl::Status CheckFacets(const MeshFile& mesh, const MeshCheckOptions& options, MeshStats& stats,
                         Progress& progress) {
  const MeshHeader& h = mesh.header();
  std::vector<uint64_t> ids(3 * std::min(kBlock, std::max<uint64_t>(h.facet_count, 1)));
  std::vector<uint64_t> referenced;  // one bit per vertex
  std::optional<MappedFile> mapped;
  const double* vertices = nullptr;
  BoundingBox referenced_bbox;
  uint64_t degenerate = 0;
  if (options.statistics) {
    if ((h.vertex_count + 7) / 8 <= options.max_bitmap_bytes) {
      referenced.assign((h.vertex_count + 63) / 64, 0);
    }
    mapped.emplace(mesh.path(), h.FacetsOffset());
    if (mapped->data()) {
      vertices = reinterpret_cast<const double*>(mapped->data() + kMeshHeaderBytes);
    }
  }
  for (uint64_t first = 0; first < h.facet_count; first += kBlock) {
    const uint64_t n = std::min(kBlock, h.facet_count - first);
    MORTAR_RETURN_IF_ERROR(mesh.ReadFacets(first, n, ids.data()));
    uint64_t largest = 0;
    for (uint64_t i = 0; i < 3 * n; ++i) largest = std::max(largest, ids[i]);
    if (largest >= h.vertex_count) {
      for (uint64_t i = 0; i < 3 * n; ++i) {
        if (ids[i] < h.vertex_count) continue;
        const uint64_t f = first + i / 3;
        return absl::InvalidArgumentError(absl::StrCat(
            mesh.path(), ": offset ", h.FacetOffset(f) + h.index_bytes * (i % 3), ": facet ", f,
            " vertex ", i % 3, " is ", ids[i], ", but the mesh has ", h.vertex_count, " vertices"));
      }
    }
    if (!referenced.empty()) {
      for (uint64_t i = 0; i < 3 * n; ++i) referenced[ids[i] >> 6] |= uint64_t{1} << (ids[i] & 63);
    }
    if (vertices) {
      for (uint64_t i = 0; i < n; ++i) {
        const double* a = vertices + 3 * ids[3 * i];
        const double* b = vertices + 3 * ids[3 * i + 1];
        const double* c = vertices + 3 * ids[3 * i + 2];
        degenerate += IsDegenerate(a, b, c) ? 1 : 0;
        referenced_bbox.Add(a);
        referenced_bbox.Add(b);
        referenced_bbox.Add(c);
      }
    }
    progress.Advance(n);
  }
  if (vertices) {
    stats.degenerate_facets = degenerate;
    stats.referenced_bbox = referenced_bbox;
  }
  if (!referenced.empty() || (options.statistics && h.vertex_count == 0)) {
    uint64_t used = 0;
    for (uint64_t word : referenced) used += static_cast<uint64_t>(std::popcount(word));
    stats.unreferenced_vertices = h.vertex_count - used;
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<MeshStats> CheckMesh(const std::string& path, const MeshCheckOptions& options) {
  MORTAR_ASSIGN_OR_RETURN(MeshFile mesh, MeshFile::Open(path));
  MeshStats stats;
  stats.path = path;
  stats.file_bytes = mesh.file().size();
  stats.index_bytes = mesh.header().index_bytes;
  stats.vertex_count = mesh.header().vertex_count;
  stats.facet_count = mesh.header().facet_count;
  Progress progress(options.progress, stats.vertex_count + stats.facet_count);
  MORTAR_RETURN_IF_ERROR(CheckVertices(mesh, stats, progress));
  MORTAR_RETURN_IF_ERROR(CheckFacets(mesh, options, stats, progress));
  stats.version = mesh.header().version();
  if (mesh.has_materials()) {
    stats.material_names = mesh.material_names();
    stats.facets_per_material.assign(stats.material_names.size(), 0);
    constexpr uint64_t kMaterialBlock = 1 << 16;
    std::vector<uint16_t> ids(kMaterialBlock);
    for (uint64_t f = 0; f < stats.facet_count; f += kMaterialBlock) {
      const uint64_t n = std::min(kMaterialBlock, stats.facet_count - f);
      MORTAR_RETURN_IF_ERROR(mesh.ReadMaterials(f, n, ids.data()));
      for (uint64_t i = 0; i < n; ++i) ++stats.facets_per_material[ids[i]];
    }
  }
  return stats;
}

}  // namespace mortar::mesh
