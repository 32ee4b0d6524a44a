#include "server/engine/facet_work.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstring>

#include "partition/morton.h"

namespace mortar::server {
namespace {

struct FacetWorkHeader {
  uint64_t job = 0;
  uint32_t round = 0;
  uint32_t rays_per_facet = 0;
  uint64_t seed = 0;
  double offset = 0;
  uint32_t two_sided = 0;
  uint32_t sky_first = 0;
  uint32_t directions = 0;
  uint32_t padding = 0;  // every byte sent is written
  uint64_t facets = 0;
};
static_assert(sizeof(FacetWorkHeader) == 56);

constexpr size_t kMakeBlock = 4096;

}  // namespace

FacetOwners::FacetOwners(const std::array<double, 6>& box, std::span<const ChunkPlace> chunks) {
  std::copy(box.begin(), box.end(), box_);
  for (const ChunkPlace& c : chunks) {
    starts_.push_back(partition::CellStart(c.header, c.header_bits));
    ranks_.push_back(c.rank);
  }
}

int FacetOwners::Owner(const double* v) const {
  if (starts_.empty()) return 0;
  // The centroid as the partitioner sums it (vertex order), in the Morton frame of the box.
  const double cx = (v[0] + v[3] + v[6]) / 3, cy = (v[1] + v[4] + v[7]) / 3;
  const uint64_t code = partition::MortonFrame::FromBox(box_).CentroidCode64(cx, cy);
  const auto at = std::upper_bound(starts_.begin(), starts_.end(), code);
  return ranks_[at == starts_.begin() ? 0 : static_cast<size_t>(at - starts_.begin()) - 1];
}

std::shared_ptr<const FacetWork> MakeFacetWork(std::shared_ptr<const FacetQuerySpec> spec,
                                               double offset, const FacetBlock& block,
                                               const std::vector<double>& xyz,
                                               const FacetOwners& owners) {
  auto work = std::make_shared<FacetWork>();
  work->spec = std::move(spec);
  work->offset = offset;
  const size_t n = block.ids.size();
  work->facets.resize(n);
  work->owner.resize(n);
  for (size_t p = 0; p < n; ++p) {
    FacetWorkItem& f = work->facets[p];
    f.id = block.ids[p];
    f.first_ray = block.ray_begin[p];
    std::copy(&xyz[9 * p], &xyz[9 * p] + 9, f.xyz);
    work->owner[p] = owners.Owner(f.xyz);
  }
  return work;
}

std::vector<char> PackFacetWork(uint64_t job, uint32_t round, const FacetWork& work,
                                std::span<const FacetWorkItem> facets) {
  const FacetQuerySpec& spec = *work.spec;
  FacetWorkHeader h;
  h.job = job;
  h.round = round;
  h.rays_per_facet = spec.rays_per_facet;
  h.seed = spec.seed;
  h.offset = work.offset;
  h.two_sided = spec.two_sided ? 1 : 0;
  h.sky_first = spec.sky_first;
  h.directions = static_cast<uint32_t>(spec.sun.size());
  h.facets = facets.size();
  const size_t dirs_bytes = spec.sun.size() * sizeof(spec.sun[0]);
  std::vector<char> buffer(sizeof h + dirs_bytes + facets.size_bytes());
  std::memcpy(buffer.data(), &h, sizeof h);
  if (dirs_bytes) std::memcpy(buffer.data() + sizeof h, spec.sun.data(), dirs_bytes);
  if (!facets.empty()) {
    std::memcpy(buffer.data() + sizeof h + dirs_bytes, facets.data(), facets.size_bytes());
  }
  return buffer;
}

bool UnpackFacetWork(const std::vector<char>& buffer, UnpackedFacetWork& out) {
  FacetWorkHeader h;
  if (buffer.size() < sizeof h) return false;
  std::memcpy(&h, buffer.data(), sizeof h);
  const uint64_t dirs_bytes = uint64_t{h.directions} * sizeof(std::array<float, 3>);
  if (h.facets > buffer.size() ||
      buffer.size() != sizeof h + dirs_bytes + h.facets * sizeof(FacetWorkItem)) {
    return false;
  }
  out.job = h.job;
  out.round = h.round;
  out.offset = h.offset;
  out.spec = std::make_shared<FacetQuerySpec>();
  out.spec->rays_per_facet = h.rays_per_facet;
  out.spec->seed = h.seed;
  out.spec->two_sided = h.two_sided != 0;
  out.spec->sky_first = h.sky_first;
  out.spec->sun.resize(h.directions);
  if (dirs_bytes) std::memcpy(out.spec->sun.data(), buffer.data() + sizeof h, dirs_bytes);
  out.facets.resize(h.facets);
  if (h.facets) {
    std::memcpy(out.facets.data(), buffer.data() + sizeof h + dirs_bytes,
                h.facets * sizeof(FacetWorkItem));
  }
  return true;
}

absl::Status EvaluateFacetWork(const raycast::ItemTracer& tracer, const FacetQuerySpec& spec,
                               double offset, std::span<const FacetWorkItem> facets,
                               std::vector<raycast::TraceResult>& results,
                               uint64_t& unreported_visits, uint64_t& rays_made) {
  // The facets as a block of their own, whose rays are the job's facet by facet.
  std::vector<uint64_t> ids(facets.size());
  std::vector<double> xyz(9 * facets.size());
  for (size_t p = 0; p < facets.size(); ++p) {
    ids[p] = facets[p].id;
    std::copy(facets[p].xyz, facets[p].xyz + 9, &xyz[9 * p]);
  }
  const std::shared_ptr<const FacetBlock> block = MakeFacetBlock(spec, std::move(ids), xyz);
  auto shared_spec = std::make_shared<const FacetQuerySpec>(spec);
  const Job::RayMaker make = FacetRayMaker(block, shared_spec, offset);
  const size_t n = block->rays();
  rays_made = n;
  std::vector<raycast::TraceItem> items(n);
  tbb::parallel_for(size_t{0}, (n + kMakeBlock - 1) / kMakeBlock, [&](size_t b) {
    const size_t first = b * kMakeBlock, count = std::min(kMakeBlock, n - first);
    std::vector<Ray> rays(count);
    make(first, count, rays.data());
    size_t p = static_cast<size_t>(
                   std::upper_bound(block->ray_begin.begin(), block->ray_begin.end(), first) -
                   block->ray_begin.begin()) -
               1;
    for (size_t k = 0; k < count; ++k) {
      const size_t r = first + k;
      while (r >= block->ray_begin[p + 1]) ++p;
      raycast::TraceItem& item = items[r];
      item.ray = rays[k];
      item.ray_index = static_cast<uint32_t>(facets[p].first_ray + (r - block->ray_begin[p]));
      item.t_best = rays[k].tfar;
    }
  });
  std::vector<raycast::TraceResult> all(n);
  if (absl::Status st = tracer.Occluded(items, {}, {}, all); !st.ok()) return st;
  results.clear();
  unreported_visits = 0;
  for (const raycast::TraceResult& r : all) {
    if (r.found || r.cursor != raycast::kRouteDone) {
      results.push_back(r);
    } else {
      unreported_visits += r.visits;
    }
  }
  return absl::OkStatus();
}

}  // namespace mortar::server
