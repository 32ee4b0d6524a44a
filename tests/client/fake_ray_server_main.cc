// fake_ray_server: the test fake RayService as a process, for trying mortar-query by hand, timing
// the client without a scene, and the Python client's tests. Prints "port N" and serves until
// killed.
//   fake_ray_server [MAX_BATCH_RAYS] [--unavailable-after N] [--delay-ms N] [--rank N]
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "tests/client/fake_ray_service.h"

int main(int argc, char** argv) {
  mortar::testing::FakeBehaviour behaviour;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--unavailable-after" && has_value) {
      behaviour.unavailable_after = std::atoi(argv[++i]);
    } else if (arg == "--delay-ms" && has_value) {
      behaviour.delay_ms = std::atoi(argv[++i]);
    } else if (arg == "--rank" && has_value) {
      behaviour.rank = static_cast<uint32_t>(std::strtoul(argv[++i], nullptr, 10));
    } else if (i == 1 && arg.find_first_not_of("0123456789") == std::string::npos) {
      behaviour.max_batch_rays = std::strtoull(argv[i], nullptr, 10);
    } else {
      std::fprintf(stderr, "fake_ray_server: unknown argument '%s'\n", argv[i]);
      return 2;
    }
  }
  mortar::testing::FakeServer server(behaviour);
  std::printf("port %d\n", server.port());
  std::fflush(stdout);
  for (;;) ::pause();
}
