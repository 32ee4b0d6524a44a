#include "raycast/chunk_halo.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>

#include "raycast/edge_index.h"
#include "raycast/triangle.h"

namespace mortar::raycast {
namespace {

using Key = std::array<uint64_t, 3>;  // a point's f64 coordinates as bits

Key KeyOf(const double* p) {
  return {std::bit_cast<uint64_t>(p[0]), std::bit_cast<uint64_t>(p[1]),
          std::bit_cast<uint64_t>(p[2])};
}

}  // namespace

ChunkSeam FindSeam(const partition::SceneChunk& chunk) {
  ChunkSeam seam;
  const uint64_t nf = chunk.facet_count();
  const uint32_t* f = chunk.facets.data();
  const double* xyz = chunk.xyz.data();
  std::vector<uint32_t> uses(chunk.vertex_count(), 0);
  // Degenerate facets are never traced, so they neither share nor end an edge.
  std::vector<uint8_t> degenerate(nf, 0);
  for (uint64_t i = 0; i < nf; ++i) {
    const uint32_t* v = f + 3 * i;
    degenerate[i] = IsDegenerateFacet(xyz + 3 * v[0], xyz + 3 * v[1], xyz + 3 * v[2]) ? 1 : 0;
    if (degenerate[i]) continue;
    for (int k = 0; k < 3; ++k) ++uses[v[k]];
  }
  const EdgeIndex edges(std::span<const uint32_t>(f, 3 * nf), chunk.vertex_count(), degenerate);
  std::vector<uint8_t> on_seam(uses.size(), 0);
  for (uint64_t i = 0; i < nf; ++i) {
    const uint32_t* v = f + 3 * i;
    if (degenerate[i] || (uses[v[0]] == 1 && uses[v[1]] == 1 && uses[v[2]] == 1)) continue;
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = v[k], b = v[(k + 1) % 3];
      if (edges.Count(a, b) + edges.Count(b, a) == 1) on_seam[a] = on_seam[b] = 1;
    }
  }
  for (uint32_t v = 0; v < on_seam.size(); ++v) {
    if (on_seam[v]) seam.vertices.push_back(v);
  }
  for (uint64_t i = 0; i < nf; ++i) {
    const uint32_t* v = f + 3 * i;
    if (!degenerate[i] && (on_seam[v[0]] || on_seam[v[1]] || on_seam[v[2]])) {
      seam.facets.push_back(static_cast<uint32_t>(i));
    }
  }
  return seam;
}

std::vector<HaloFacet> SeamFacets(const partition::SceneChunk& chunk, const ChunkSeam& seam) {
  std::vector<HaloFacet> out(seam.facets.size());
  for (size_t j = 0; j < seam.facets.size(); ++j) {
    const uint32_t i = seam.facets[j];
    out[j].id = chunk.global_ids[i];
    out[j].material = chunk.materials.empty() ? 0 : chunk.materials[i];
    for (int k = 0; k < 3; ++k) {
      std::memcpy(out[j].xyz + 3 * k, chunk.xyz.data() + 3 * uint64_t{chunk.facets[3 * i + k]},
                  3 * sizeof(double));
    }
  }
  return out;
}

std::vector<HaloFacet> SelectHalo(const partition::SceneChunk& chunk, const ChunkSeam& seam,
                                  std::span<const HaloFacet> candidates) {
  std::vector<HaloFacet> halo;
  if (seam.vertices.empty()) return halo;
  std::vector<Key> keys;
  keys.reserve(seam.vertices.size());
  for (uint32_t v : seam.vertices) keys.push_back(KeyOf(chunk.xyz.data() + 3 * uint64_t{v}));
  std::sort(keys.begin(), keys.end());
  const uint64_t* own_begin = chunk.global_ids.data();
  const uint64_t* own_end = own_begin + chunk.global_ids.size();
  for (const HaloFacet& c : candidates) {
    bool touches = false;
    for (int k = 0; k < 3 && !touches; ++k) {
      const double* p = c.xyz + 3 * k;
      touches = InBox(p, chunk.aabb) && std::binary_search(keys.begin(), keys.end(), KeyOf(p));
    }
    if (touches && !std::binary_search(own_begin, own_end, c.id)) halo.push_back(c);
  }
  std::sort(halo.begin(), halo.end(),
            [](const HaloFacet& a, const HaloFacet& b) { return a.id < b.id; });
  halo.erase(std::unique(halo.begin(), halo.end(),
                         [](const HaloFacet& a, const HaloFacet& b) { return a.id == b.id; }),
             halo.end());
  return halo;
}

std::vector<std::vector<HaloFacet>> BuildHalos(std::span<const partition::SceneChunk> chunks) {
  std::vector<ChunkSeam> seams;
  std::vector<std::vector<HaloFacet>> offered;
  for (const partition::SceneChunk& c : chunks) {
    seams.push_back(FindSeam(c));
    offered.push_back(SeamFacets(c, seams.back()));
  }
  std::vector<std::vector<HaloFacet>> halos(chunks.size());
  std::vector<HaloFacet> candidates;
  for (size_t d = 0; d < chunks.size(); ++d) {
    candidates.clear();
    for (size_t c = 0; c < chunks.size(); ++c) {
      if (c == d || !BoxesTouch(chunks[c].aabb, chunks[d].aabb)) continue;
      candidates.insert(candidates.end(), offered[c].begin(), offered[c].end());
    }
    halos[d] = SelectHalo(chunks[d], seams[d], candidates);
  }
  return halos;
}

}  // namespace mortar::raycast
