// One mortard for a whole test binary: starting it under mpiexec is the slow part, so a global
// test environment starts it once, on a generated landscape, and stops it after the last test.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "tests/common/test_support.h"
#include "tests/server/server_process.h"
#include "tests/server/server_test_util.h"

namespace mortar::testing {

struct SharedServerConfig {
  LandscapeSpec landscape;
  uint64_t min_facets_per_chunk = 2000;
  std::vector<std::string> extra_args;  // e.g. {"--max-batch-rays", "1000"}
};

struct SharedServer {
  TempDir dir;
  std::string mesh;  // dir/land.mesh
  std::unique_ptr<ServerProcess> server;
  MeshReference reference;  // of `mesh`
};

// Serves the landscape at TestNp() ranks from before the first test, and expects a clean exit
// (ExpectCleanStop) after the last. Register one per binary with AddSharedServer.
class SharedServerEnvironment : public ::testing::Environment {
 public:
  explicit SharedServerEnvironment(SharedServerConfig config) : config_(std::move(config)) {}

  void SetUp() final;
  void TearDown() final;

  // Null when the server did not start, so that each test can fail saying so.
  SharedServer* shared() const { return shared_.get(); }

 protected:
  // A test's own state made from the serving server, once, before the first test; a fatal failure
  // here counts as the server not starting.
  virtual void Prepare(const SharedServer&) {}

 private:
  SharedServerConfig config_;
  std::unique_ptr<SharedServer> shared_;
};

// Registers `env` (owned by GoogleTest from then on) and returns it, for a namespace-scope
// initialiser.
template <class Env>
Env* AddSharedServer(Env* env) {
  ::testing::AddGlobalTestEnvironment(env);
  return env;
}

}  // namespace mortar::testing
