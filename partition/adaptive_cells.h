// Adaptive headers (FORMATS.md §2.1, the report's §5.2.2): a Morton cell holding more than
// M = max_facets_per_chunk facets is replaced by its non-empty children of two more bits, until
// none does or the cells reach 64 bits. The resulting cells are the Scene Chunks.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/big_vector.h"
#include "partition/morton.h"

namespace mortar::partition {

// A cell (bits b, prefix h): the facets whose code satisfies code >> (84 - b) == h.
struct Cell {
  uint64_t prefix = 0;
  int bits = 0;
  uint64_t count = 0;  // facets, all ranks
  uint64_t start() const { return CellStart(prefix, bits); }
};

struct AdaptiveCells {
  std::vector<Cell> cells;     // non-empty, in curve order (ascending start)
  std::vector<uint64_t> starts;  // cells[i].start(), for CellOf
  uint64_t rounds = 0;         // collective histogram rounds past the base one
  uint64_t split_cells = 0;    // cells that were split, all levels
  // The index of the cell that holds a facet of this code's top 64 bits; the code must be one
  // the cells were made from.
  size_t CellOf(uint64_t code64) const;
};

// Collective. `codes64` holds the top 64 bits of the code of each of this rank's facets;
// `base_bits` is n (at most kMaxHeaderBits: the base histogram is dense). The base cells' counts
// come from one allreduce of the dense 2^n histogram; each further level reduces only the four
// children's counts of the cells that split at the level before, so the rounds are bounded by
// the depth and the bytes by the number of splitting cells; no rank ever sees another's codes.
// max_facets == 0: no splitting. The same cells on every rank, for any rank count.
absl::StatusOr<AdaptiveCells> MakeAdaptiveCells(MPI_Comm comm, const BigVector<uint64_t>& codes64,
                                                int base_bits, uint64_t max_facets);

}  // namespace mortar::partition
