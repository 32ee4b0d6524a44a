// fake_ray_server: the test fake RayService as a process, for trying mortar-query by hand or
// timing the client without a scene. Prints "port N" and serves until killed.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>

#include "tests/client/fake_ray_service.h"

int main(int argc, char** argv) {
  mortar::testing::FakeBehaviour behaviour;
  if (argc > 1) behaviour.max_batch_rays = std::strtoull(argv[1], nullptr, 10);
  mortar::testing::FakeServer server(behaviour);
  std::printf("port %d\n", server.port());
  std::fflush(stdout);
  for (;;) ::pause();
}
