#include "partition/adaptive_cells.h"

#include <algorithm>

#include "common/mpi_util.h"
#include "common/status_macros.h"

namespace mortar::partition {

size_t AdaptiveCells::CellOf(uint64_t code64) const {
  // Cells are disjoint and cover every facet, so a facet's cell is the last one starting at or
  // before its code.
  const auto it = std::upper_bound(starts.begin(), starts.end(), code64);
  return static_cast<size_t>(it - starts.begin()) - 1;
}

absl::StatusOr<AdaptiveCells> MakeAdaptiveCells(MPI_Comm comm, const BigVector<uint64_t>& codes64,
                                                int base_bits, uint64_t max_facets) {
  AdaptiveCells out;
  std::vector<uint64_t> histogram(uint64_t{1} << base_bits, 0);
  for (uint64_t c : codes64) ++histogram[CellPrefix(c, base_bits)];
  MORTAR_RETURN_IF_ERROR(AllreduceSum(comm, histogram));

  // The cells of the current level that split, ascending, and this rank's facets inside them.
  std::vector<uint64_t> splitting;
  auto splits = [&](uint64_t count, int bits) {
    return max_facets > 0 && count > max_facets && bits + 2 <= 64;
  };
  for (uint64_t h = 0; h < histogram.size(); ++h) {
    if (histogram[h] == 0) continue;
    if (splits(histogram[h], base_bits)) {
      splitting.push_back(h);
    } else {
      out.cells.push_back({h, base_bits, histogram[h]});
    }
  }
  histogram = {};
  std::vector<uint64_t> active;  // indices into codes64 of facets in splitting cells
  if (!splitting.empty()) {
    for (uint64_t f = 0; f < codes64.size(); ++f) {
      if (std::binary_search(splitting.begin(), splitting.end(),
                             CellPrefix(codes64[f], base_bits))) {
        active.push_back(f);
      }
    }
  }
  for (int bits = base_bits; !splitting.empty(); bits += 2) {
    // Counts of the four children (next X bit, next Y bit) of every splitting cell.
    std::vector<uint64_t> children(4 * splitting.size(), 0);
    std::vector<uint64_t> child_of(active.size());
    for (size_t i = 0; i < active.size(); ++i) {
      const uint64_t code = codes64[active[i]];
      const size_t cell = static_cast<size_t>(
          std::lower_bound(splitting.begin(), splitting.end(), CellPrefix(code, bits)) -
          splitting.begin());
      const uint64_t child = 4 * cell + (CellPrefix(code, bits + 2) & 3);
      ++children[child];
      child_of[i] = child;
    }
    MORTAR_RETURN_IF_ERROR(AllreduceSum(comm, children));
    ++out.rounds;
    out.split_cells += splitting.size();
    std::vector<uint64_t> next;
    std::vector<uint8_t> child_splits(children.size(), 0);
    for (size_t c = 0; c < children.size(); ++c) {
      if (children[c] == 0) continue;
      const uint64_t prefix = 4 * splitting[c / 4] + (c & 3);
      if (splits(children[c], bits + 2)) {
        next.push_back(prefix);  // ascending: parents ascend, and children within a parent
        child_splits[c] = 1;
      } else {
        out.cells.push_back({prefix, bits + 2, children[c]});
      }
    }
    size_t kept = 0;
    for (size_t i = 0; i < active.size(); ++i) {
      if (child_splits[child_of[i]]) active[kept++] = active[i];
    }
    active.resize(kept);
    splitting = std::move(next);
  }
  std::sort(out.cells.begin(), out.cells.end(),
            [](const Cell& a, const Cell& b) { return a.start() < b.start(); });
  out.starts.reserve(out.cells.size());
  for (const Cell& c : out.cells) out.starts.push_back(c.start());
  return out;
}

}  // namespace mortar::partition
