// `mortar-query intersect-all`: every surface each ray crosses (IntersectAll), up to --max-hits a
// ray, to a CSV file of one line per hit (client/multi_hit_file.h), or for one --ray, printed.
#include <cinttypes>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/multi_hit_file.h"
#include "client/ray_files.h"
#include "client/tools/commands.h"

namespace mortar::client {

int RunIntersectAll(Client& client, const IntersectAllArgs& args, ProgressBar& bar) {
  if (!args.ray_text.empty()) {
    absl::StatusOr<Ray> ray = ParseRayText(args.ray_text);
    if (!ray.ok()) {
      return Fail(kExitBadInput, absl::InvalidArgumentError(absl::StrCat(
                                     "--ray '", args.ray_text, "': ", ray.status().message())));
    }
    absl::StatusOr<MultiHits> all = client.IntersectAll({&*ray, 1}, args.max_hits);
    if (!all.ok()) return Fail(kExitServerError, all.status());
    const std::span<const Hit> hits = all->of(0);
    std::printf("%zu hit%s%s\n", hits.size(), hits.size() == 1 ? "" : "s",
                all->more[0] ? " (more lie beyond --max-hits)" : "");
    for (size_t k = 0; k < hits.size(); ++k) {
      const Hit& h = hits[k];
      std::printf("  %zu  t %.17g  facet %" PRIu64 "  point %.17g, %.17g, %.17g\n", k, h.t, h.facet,
                  ray->origin[0] + h.t * ray->dir[0], ray->origin[1] + h.t * ray->dir[1],
                  ray->origin[2] + h.t * ray->dir[2]);
    }
    return kExitOk;
  }
  if (args.rays_path.empty() || args.out_path.empty()) {
    std::fprintf(stderr, "mortar-query: give --rays FILE and --out FILE.csv, or --ray\n");
    return kExitBadInput;
  }
  absl::StatusOr<std::unique_ptr<RayReader>> reader = RayReader::Open(args.rays_path);
  if (!reader.ok()) return Fail(kExitBadInput, reader.status());
  absl::StatusOr<std::unique_ptr<MultiHitCsvWriter>> writer =
      MultiHitCsvWriter::Create(args.out_path, args.columns);
  if (!writer.ok()) {
    return Fail(absl::IsInvalidArgument(writer.status()) ? kExitBadInput : kExitWriteFailed,
                writer.status());
  }
  bool source_failed = false, sink_failed = false;
  std::vector<Ray> block;
  RaySource next = [&]() -> absl::StatusOr<std::span<const Ray>> {
    absl::Status s = (*reader)->ReadBlock(size_t{1} << 16, block);
    if (!s.ok()) {
      source_failed = true;
      return s;
    }
    return std::span<const Ray>(block);
  };
  absl::Status status = client.IntersectAllBlocks(
      next, args.max_hits,
      [&](const MultiHits& part) {
        absl::Status s = (*writer)->Append(part);
        sink_failed = !s.ok();
        return s;
      },
      (*reader)->count().value_or(0));
  if (status.ok()) status = (*writer)->Commit(), sink_failed = !status.ok();
  bar.Finish();
  return FileQueryExit(status, source_failed, sink_failed);
}

}  // namespace mortar::client
