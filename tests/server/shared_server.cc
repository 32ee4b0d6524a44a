#include "tests/server/shared_server.h"

namespace mortar::testing {

void SharedServerEnvironment::SetUp() {
  auto s = std::make_unique<SharedServer>();
  s->mesh = s->dir.File("land.mesh");
  std::string error;
  ASSERT_TRUE(WriteLandscape(config_.landscape, s->mesh, error)) << error;
  ServerConfig config;
  config.np = TestNp();
  config.mesh = s->mesh;
  config.min_facets_per_chunk = config_.min_facets_per_chunk;
  config.extra_args = config_.extra_args;
  s->server = std::make_unique<ServerProcess>(config, s->dir.path());
  ASSERT_TRUE(s->server->StartServing(error)) << error;
  absl::StatusOr<MeshReference> ref = LoadReference(s->mesh);
  ASSERT_TRUE(ref.ok()) << ref.status();
  s->reference = std::move(*ref);
  Prepare(*s);
  if (::testing::Test::HasFatalFailure()) return;
  shared_ = std::move(s);
}

void SharedServerEnvironment::TearDown() {
  if (shared_ == nullptr) return;
  ExpectCleanStop(*shared_->server);
  shared_.reset();
}

}  // namespace mortar::testing
