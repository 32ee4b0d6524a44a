#include "raycast/grid_patches.h"

#include <algorithm>
#include <array>
#include <unordered_map>

namespace mortar::raycast {
namespace {

using Corners = std::array<uint32_t, 4>;

uint64_t Key(uint32_t a, uint32_t b) { return (uint64_t{a} << 32) | b; }

// A quad as a cell: its corners, or turned by 180 degrees.
Corners CellCorners(std::span<const uint32_t> quads, uint32_t quad, bool turned) {
  const uint32_t* q = quads.data() + 4 * uint64_t{quad};
  return turned ? Corners{q[2], q[3], q[0], q[1]} : Corners{q[0], q[1], q[2], q[3]};
}

// Quads by one side (two corners, in a turn), for finding a cell's neighbour: a key held by two
// quads is no one's (kNone).
class SideIndex {
 public:
  static constexpr uint32_t kNone = UINT32_MAX;
  void Add(uint64_t key, uint32_t quad, bool turned) {
    const uint32_t value = 2 * quad + (turned ? 1 : 0);
    auto [it, fresh] = map_.emplace(key, value);
    if (!fresh && it->second != value) it->second = kNone;
  }
  // 2 * quad + turned, or kNone.
  uint32_t Find(uint64_t key) const {
    auto it = map_.find(key);
    return it == map_.end() ? kNone : it->second;
  }
  void Reserve(size_t n) { map_.reserve(n); }

 private:
  std::unordered_map<uint64_t, uint32_t> map_;
};

}  // namespace

GridPatches FindGridPatches(std::span<const uint32_t> quads, uint32_t max_side,
                            uint32_t min_cells) {
  const uint32_t n = static_cast<uint32_t>(quads.size() / 4);
  GridPatches out;
  out.in_patch.assign(n, 0);
  // A cell's left side is (corner 0, corner 3), its bottom side (corner 0, corner 1).
  SideIndex left, bottom;
  left.Reserve(2 * n);
  bottom.Reserve(2 * n);
  for (uint32_t q = 0; q < n; ++q) {
    for (bool turned : {false, true}) {
      const Corners c = CellCorners(quads, q, turned);
      left.Add(Key(c[0], c[3]), q, turned);
      bottom.Add(Key(c[0], c[1]), q, turned);
    }
  }
  std::vector<Corners> rows;  // the patch being grown, cell by cell, row by row
  std::vector<uint32_t> row_quads, row_turned;
  for (uint32_t origin = 0; origin < n; ++origin) {
    if (out.in_patch[origin]) continue;
    rows.clear();
    row_quads.clear();
    row_turned.clear();
    auto take = [&](uint32_t found) {
      rows.push_back(CellCorners(quads, found / 2, found % 2));
      row_quads.push_back(found / 2);
      row_turned.push_back(found % 2);
      out.in_patch[found / 2] = 1;  // provisional: released if the patch is too small
    };
    auto free_cell = [&](uint32_t found) {
      return found != SideIndex::kNone && !out.in_patch[found / 2];
    };
    take(2 * origin);
    // The first row, to the right.
    while (rows.size() < max_side) {
      const Corners& last = rows.back();
      const uint32_t found = left.Find(Key(last[1], last[2]));
      if (!free_cell(found)) break;
      take(found);
    }
    const uint32_t width = static_cast<uint32_t>(rows.size());
    uint32_t height = 1;
    // Further rows while every cell above the last row is there and meets its left neighbour.
    while (height < max_side) {
      const size_t below = rows.size() - width;
      bool whole = true;
      for (uint32_t i = 0; i < width && whole; ++i) {
        const Corners& under = rows[below + i];
        const uint32_t found = bottom.Find(Key(under[3], under[2]));
        if (!free_cell(found)) {
          whole = false;
          break;
        }
        const Corners c = CellCorners(quads, found / 2, found % 2);
        if (i > 0 && c[0] != rows.back()[1]) whole = false;
        if (i > 0 && c[3] != rows.back()[2]) whole = false;
        if (whole) take(found);
      }
      if (!whole) {
        // Give back the cells of the row that did not complete.
        while (rows.size() > below + width) {
          out.in_patch[row_quads.back()] = 0;
          rows.pop_back();
          row_quads.pop_back();
          row_turned.pop_back();
        }
        break;
      }
      ++height;
    }
    if (width * height < min_cells) {
      for (uint32_t q : row_quads) out.in_patch[q] = 0;
      continue;
    }
    out.patches.push_back({static_cast<uint32_t>(out.quad_of_cell.size()),
                           static_cast<uint16_t>(width), static_cast<uint16_t>(height)});
    out.quad_of_cell.insert(out.quad_of_cell.end(), row_quads.begin(), row_quads.end());
    out.turned.insert(out.turned.end(), row_turned.begin(), row_turned.end());
    // Corners row by row: each row's bottom corners, then the top row's top corners.
    for (uint32_t j = 0; j <= height; ++j) {
      for (uint32_t i = 0; i <= width; ++i) {
        const bool top = j == height, right = i == width;
        const Corners& c = rows[(top ? j - 1 : j) * width + (right ? i - 1 : i)];
        out.corners.push_back(top ? (right ? c[2] : c[3]) : (right ? c[1] : c[0]));
      }
    }
  }
  return out;
}

}  // namespace mortar::raycast
