// Benchmark, not a test: the in-process client's side of the transport floor for a ray file, the
// figure mortar-query's own share is measured against (tests/bench/cli_transport_bench.sh). Reads
// the rays into memory (not timed), then times Client::IntersectInto against TARGET with the
// given hit fields: median seconds of REPEAT calls after one warm-up.
//   client_floor_bench TARGET RAYS_FILE REPEAT [FIELD ...]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "client/client.h"
#include "client/ray_files.h"
#include "common/hit_fields.h"

int main(int argc, char** argv) {
  using namespace mortar;
  if (argc < 4) {
    std::fprintf(stderr, "usage: client_floor_bench TARGET RAYS_FILE REPEAT [FIELD ...]\n");
    return 2;
  }
  absl::StatusOr<std::vector<Ray>> rays = client::ReadAllRays(argv[2]);
  if (!rays.ok()) {
    std::fprintf(stderr, "%s\n", rays.status().ToString().c_str());
    return 1;
  }
  client::ClientOptions options;
  options.target = argv[1];
  if (argc > 4) {
    absl::StatusOr<uint32_t> fields =
        ParseHitFields(std::vector<std::string>(argv + 4, argv + argc), "fields");
    if (!fields.ok()) {
      std::fprintf(stderr, "%s\n", fields.status().ToString().c_str());
      return 2;
    }
    options.hit_fields = *fields;
  }
  absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
  if (!c.ok()) return 1;
  std::vector<Hit> hits(rays->size());
  std::vector<double> seconds;
  const int repeat = std::max(1, std::atoi(argv[3]));
  for (int i = 0; i <= repeat; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    if (absl::Status s = (*c)->IntersectInto(*rays, hits); !s.ok()) {
      std::fprintf(stderr, "%s\n", s.ToString().c_str());
      return 1;
    }
    if (i > 0) {
      seconds.push_back(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  std::sort(seconds.begin(), seconds.end());
  std::printf("%.6f s median, %zu rays, %lu sent in f64\n", seconds[seconds.size() / 2],
              rays->size(), static_cast<unsigned long>((*c)->last_f64_rays()));
  return 0;
}
