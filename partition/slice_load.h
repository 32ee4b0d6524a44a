// Step 1 of the pipeline (report §2.4): each rank reads its slice of facets straight from the
// mesh file, then only the vertices those facets use.
#pragma once

#include <mpi.h>

#include <array>
#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "mesh/mesh_reader.h"
#include "partition/remap.h"

namespace mortar::partition {

// Facets [begin, end) of rank `rank` of `ranks`: rank r starts at r·floor(N/P) and the last rank
// runs to N (report eqs. 2.3–2.4).
struct FacetSlice {
  uint64_t begin = 0, end = 0;
  uint64_t size() const { return end - begin; }
};
FacetSlice SliceForRank(uint64_t facet_count, int rank, int ranks);

// Vertex ids [begin, end) whose coordinates rank `rank` checks for finiteness: the same split
// applied to the vertex array.
FacetSlice VertexSliceForRank(uint64_t vertex_count, int rank, int ranks);

// One rank's slice after loading: the x and y of every facet corner (all a Morton code needs) and
// the box of the vertices the slice uses. Memory is 48 bytes a facet, whatever the file order: a
// rank never holds the coordinates of all the vertices its facets touch, which in a shuffled file
// is nearly every vertex of the mesh on every rank.
struct LoadedSlice {
  FacetSlice facets;
  BigVector<double> corner_xy;  // 6 per facet: x, y of its vertices in the facet's order
  std::array<double, 6> box;    // min x, y, z, max x, y, z; min > max when the slice is empty
  uint64_t bytes_read = 0;
};

// Reads this rank's facets, checks every id < vertex_count (the error names the facet and its
// file offset), sorts the references by vertex id and streams the referenced vertices through in
// that order, reading neighbouring ids in one go, to scatter their x and y to the corners.
// Finiteness is CheckVerticesFinite's job, over every vertex of the file. Not collective.
absl::StatusOr<LoadedSlice> LoadSlice(const mesh::MeshFile& mesh, FacetSlice slice);

// Checks vertices [slice.begin, slice.end) are finite, streaming in bounded memory; the error
// names the vertex, the axis and the file offset. Not collective.
absl::Status CheckVerticesFinite(const mesh::MeshFile& mesh, FacetSlice vertices, uint64_t* bytes_read);

// Reads the vertices `ids` (sorted, unique) into out[3*i..]: runs of ids closer than a few KiB
// apart are fetched in one read and the gaps discarded. `staging`, when given, holds the gapped
// reads and keeps its memory for the next call.
absl::Status FetchVertices(const mesh::MeshFile& mesh, const uint64_t* ids, uint64_t count, double* out,
                           uint64_t* bytes_read, BigVector<double>* staging = nullptr);

}  // namespace mortar::partition
