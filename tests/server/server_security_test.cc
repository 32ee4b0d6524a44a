// Who may call mortard (server/service/security.h): bearer tokens checked before any handler
// (re-read on SIGHUP), health open or not, TLS and mutual TLS from certificates made here with
// openssl (never a committed key), the clients (C++ library and mortar-query) carrying both, and
// the refusal to listen off loopback unprotected. A DRIVER test run at MORTAR_TEST_NP = 1, 2.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/common/test_support.h"
#include "tests/raycast/raycast_test_util.h"
#include "tests/server/server_process.h"
#include "tests/server/server_test_util.h"

namespace mortar::testing {
namespace {

constexpr double kStopTimeoutS = 60;
const LandscapeSpec kSmall = {24, 1, 1, 1.0, {0, 0, 0}, 5};
const char* kTokenA = "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa-first";
const char* kTokenB = "bbbbbbbbbbbbbbbbbbbbbbbbbbbbbbbb-second";

// A CA, a server certificate for 127.0.0.1 and localhost, and a client certificate, all signed by
// the CA; and a second CA that signed nothing here.
struct Certificates {
  std::string ca, other_ca, server_cert, server_key, client_cert, client_key;
};

bool Openssl(const std::vector<std::string>& args, std::string& error) {
  std::vector<std::string> argv = {"openssl"};
  argv.insert(argv.end(), args.begin(), args.end());
  const CommandResult r = RunCommand(argv, 60);
  if (r.exit_code != 0) error += "openssl failed: " + r.output;
  return r.exit_code == 0;
}

bool MakeCertificates(const TempDir& dir, Certificates& c, std::string& error) {
  const std::string ext = dir.File("san.ext");
  WriteFileBytes(ext, "subjectAltName=IP:127.0.0.1,DNS:localhost\n");
  c.ca = dir.File("ca.pem");
  c.other_ca = dir.File("other-ca.pem");
  c.server_cert = dir.File("server.pem");
  c.server_key = dir.File("server.key");
  c.client_cert = dir.File("client.pem");
  c.client_key = dir.File("client.key");
  const std::string ca_key = dir.File("ca.key"), other_key = dir.File("other-ca.key");
  for (const auto& [cert, key, name] : {std::tuple{c.ca, ca_key, "/CN=mortar test CA"},
                                        std::tuple{c.other_ca, other_key, "/CN=another CA"}}) {
    if (!Openssl({"req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", name,
                  "-keyout", key, "-out", cert},
                 error)) {
      return false;
    }
  }
  for (const auto& [cert, key, name] :
       {std::tuple{c.server_cert, c.server_key, "/CN=localhost"},
        std::tuple{c.client_cert, c.client_key, "/CN=sensor engine"}}) {
    const std::string csr = cert + ".csr";
    if (!Openssl(
            {"req", "-newkey", "rsa:2048", "-nodes", "-subj", name, "-keyout", key, "-out", csr},
            error) ||
        !Openssl({"x509", "-req", "-in", csr, "-CA", c.ca, "-CAkey", ca_key, "-CAcreateserial",
                  "-days", "2", "-extfile", ext, "-out", cert},
                 error)) {
      return false;
    }
  }
  return true;
}

class ServerSecurity : public ::testing::Test {
 protected:
  void SetUp() override {
    mesh_ = dir_.File("small.mesh");
    absl::StatusOr<MeshReference> ref = WriteLandscapeAndReference(kSmall, mesh_);
    ASSERT_TRUE(ref.ok()) << ref.status();
    rays_ = raycast::testing::LandscapeRays(ref->bounds, 3000, 4);
    expected_ = raycast::testing::ReferenceHits(*ref->tracer, rays_);
    tokens_ = dir_.File("tokens");
    WriteFileBytes(tokens_, std::string("# the sensor engine\n  ") + kTokenA + "  \n\n");
  }

  ServerConfig Config() const {
    ServerConfig c;
    c.np = TestNp();
    c.mesh = mesh_;
    c.min_facets_per_chunk = 300;
    return c;
  }

  // A client's Intersect on `server` with these options' security: the status, and the hits
  // checked against the reference when it succeeded.
  absl::Status Call(const ServerProcess& server, const std::string& token,
                    const std::string& tls_ca = "", const std::string& tls_cert = "",
                    const std::string& tls_key = "") {
    client::ClientOptions o;
    o.target = server.address();
    o.deadline_seconds = 20;
    o.token = token;
    o.tls_ca = tls_ca;
    o.tls_cert = tls_cert;
    o.tls_key = tls_key;
    absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(o);
    if (!c.ok()) return c.status();
    absl::StatusOr<std::vector<Hit>> hits = (*c)->Intersect(rays_);
    if (!hits.ok()) return hits.status();
    const raycast::testing::Agreement a = raycast::testing::Compare(rays_, *hits, expected_, 1e-3);
    EXPECT_LE(a.hit_mismatch, rays_.size() / 1000) << raycast::testing::Describe(a);
    EXPECT_LE(a.facet_mismatch_far, rays_.size() / 1000) << raycast::testing::Describe(a);
    return absl::OkStatus();
  }

  TempDir dir_;
  std::string mesh_, tokens_;
  std::vector<Ray> rays_;
  std::vector<Hit> expected_;
};

// grpc.health.v1.Health/Check without a token: its status code.
grpc::StatusCode HealthWithoutToken(const std::string& address) {
  auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  return health->Check(&context, request, &response).error_code();
}

// Waits until `server`'s logs contain `text` (SIGHUP is handled on the watcher thread).
bool LogsSoon(const ServerProcess& server, const std::string& text) {
  for (int i = 0; i < 100; ++i) {
    if (Contains(server.Stdout() + server.Stderr(), text)) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

TEST_F(ServerSecurity, TokensAreCheckedBeforeAnyHandlerAndReloadedOnSighup) {
  ServerConfig config = Config();
  config.extra_args = {"--token-file", tokens_};
  config.token = kTokenA;
  ServerProcess server(config, dir_.path());
  std::string error;
  ASSERT_TRUE(server.StartServing(error)) << error;
  EXPECT_TRUE(Contains(server.Stdout() + server.Stderr(),
                       "bearer tokens from " + tokens_ + " (1), health open to all"))
      << server.Logs();
  EXPECT_TRUE(Call(server, kTokenA).ok());
  for (const std::string& bad : {std::string(), std::string(kTokenB), std::string(kTokenA) + "x",
                                 std::string(kTokenA).substr(1)}) {
    const absl::Status st = Call(server, bad);
    EXPECT_EQ(st.code(), absl::StatusCode::kUnauthenticated) << "token '" << bad << "': " << st;
    EXPECT_TRUE(
        Contains(std::string(st.message()), bad.empty() ? "needs a bearer token" : "not valid"))
        << st;
  }
  EXPECT_EQ(HealthWithoutToken(server.address()), grpc::StatusCode::OK);

  // mortar-query carries the token from --token-file (or MORTAR_TOKEN_FILE).
  const std::string rays_csv = dir_.File("rays.csv"), hits_csv = dir_.File("hits.csv");
  std::string csv;
  for (size_t i = 0; i < 10; ++i) {
    const Ray& r = rays_[i];
    csv += std::to_string(r.origin[0]) + "," + std::to_string(r.origin[1]) + "," +
           std::to_string(r.origin[2]) + "," + std::to_string(r.dir[0]) + "," +
           std::to_string(r.dir[1]) + "," + std::to_string(r.dir[2]) + "\n";
  }
  WriteFileBytes(rays_csv, csv);
  const std::vector<std::string> query = {ToolPath("mortar-query"),
                                          "--server",
                                          server.address(),
                                          "intersect",
                                          "--rays",
                                          rays_csv,
                                          "--out",
                                          hits_csv};
  CommandResult without = RunCommand(query);
  EXPECT_EQ(without.exit_code, 3) << without.output;
  EXPECT_TRUE(Contains(without.output, "UNAUTHENTICATED")) << without.output;
  std::vector<std::string> with = query;
  with.insert(with.begin() + 1, {"--token-file", tokens_});
  const CommandResult ok = RunCommand(with);
  EXPECT_EQ(ok.exit_code, 0) << ok.output;

  // SIGHUP to rank 0 reads the file again: the new token works, the old one no longer does.
  WriteFileBytes(tokens_, std::string(kTokenB) + "\n");
  ASSERT_EQ(::kill(server.rank0_pid(), SIGHUP), 0);
  ASSERT_TRUE(LogsSoon(server, "SIGHUP: 1 tokens from " + tokens_)) << server.Logs();
  EXPECT_TRUE(Call(server, kTokenB).ok());
  EXPECT_EQ(Call(server, kTokenA).code(), absl::StatusCode::kUnauthenticated);
  // A file that can't be used then keeps the tokens in force, saying why.
  WriteFileBytes(tokens_, "short\n");
  ASSERT_EQ(::kill(server.rank0_pid(), SIGHUP), 0);
  ASSERT_TRUE(LogsSoon(server, "tokens not reloaded, the 1 in force stay")) << server.Logs();
  EXPECT_TRUE(Call(server, kTokenB).ok());
  ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  EXPECT_EQ(server.exit_code(), 0) << server.Logs();
}

TEST_F(ServerSecurity, HealthNeedsATokenWhenAskedTo) {
  ServerConfig config = Config();
  config.extra_args = {"--token-file", tokens_, "--no-open-health"};
  config.token = kTokenA;
  ServerProcess server(config, dir_.path());
  std::string error;
  ASSERT_TRUE(server.StartServing(error)) << error;
  EXPECT_EQ(HealthWithoutToken(server.address()), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(Call(server, kTokenA).ok());
  ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
}

TEST_F(ServerSecurity, TlsAndMutualTls) {
  Certificates certs;
  std::string error;
  ASSERT_TRUE(MakeCertificates(dir_, certs, error)) << error;
  {
    ServerConfig config = Config();
    config.extra_args = {"--tls-cert",     certs.server_cert, "--tls-key",
                         certs.server_key, "--token-file",    tokens_};
    config.tls_ca = certs.ca;
    config.token = kTokenA;
    ServerProcess server(config, dir_.path());
    ASSERT_TRUE(server.StartServing(error)) << error;
    EXPECT_TRUE(
        Contains(server.Stdout() + server.Stderr(), "TLS (certificate " + certs.server_cert))
        << server.Logs();
    EXPECT_TRUE(Call(server, kTokenA, certs.ca).ok());
    EXPECT_EQ(Call(server, "", certs.ca).code(), absl::StatusCode::kUnauthenticated);
    // The Python client: TLS with the CA and the token file, and refused without the token.
    const std::string script =
        "import sys, mortar_client as m\n"
        "c = m.Client(sys.argv[1], deadline=20, tls_ca=sys.argv[2], token_file=sys.argv[3])\n"
        "print('facets', c.scene_info().facet_count)\n"
        "try:\n"
        "    m.Client(sys.argv[1], deadline=20, tls_ca=sys.argv[2]).scene_info()\n"
        "except m.MortarError as e:\n"
        "    print('refused', e.code.name)\n";
    const std::string py = dir_.File("tls_check.py");
    WriteFileBytes(py, script);
    const CommandResult r = RunCommand({"env", "PYTHONPATH=" MORTAR_PYTHON_DIR, Python(), py,
                                        server.address(), certs.ca, tokens_});
    EXPECT_EQ(r.exit_code, 0) << r.output;
    EXPECT_TRUE(Contains(r.output, "facets ")) << r.output;
    EXPECT_TRUE(Contains(r.output, "refused UNAUTHENTICATED")) << r.output;
    // A plain client, or one trusting another CA, gets no connection at all.
    EXPECT_EQ(Call(server, kTokenA).code(), absl::StatusCode::kUnavailable);
    EXPECT_EQ(Call(server, kTokenA, certs.other_ca).code(), absl::StatusCode::kUnavailable);
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  }
  {
    ServerConfig config = Config();
    config.extra_args = {"--tls-cert",     certs.server_cert, "--tls-key",
                         certs.server_key, "--tls-client-ca", certs.ca};
    config.tls_ca = certs.ca;
    config.tls_cert = certs.client_cert;
    config.tls_key = certs.client_key;
    ServerProcess server(config, dir_.path());
    ASSERT_TRUE(server.StartServing(error)) << error;
    EXPECT_TRUE(Contains(server.Stdout() + server.Stderr(), "mutual TLS")) << server.Logs();
    EXPECT_TRUE(Call(server, "", certs.ca, certs.client_cert, certs.client_key).ok());
    EXPECT_EQ(Call(server, "", certs.ca).code(), absl::StatusCode::kUnavailable)
        << "a client without a certificate";
    // mortar-query with --tls-ca, --tls-cert and --tls-key.
    CommandResult info =
        RunCommand({ToolPath("mortar-query"), "--server", server.address(), "--tls-ca", certs.ca,
                    "--tls-cert", certs.client_cert, "--tls-key", certs.client_key, "info"});
    EXPECT_EQ(info.exit_code, 0) << info.output;
    EXPECT_TRUE(Contains(info.output, "\"facet_count\"")) << info.output;
    info = RunCommand(
        {ToolPath("mortar-query"), "--server", server.address(), "--tls-ca", certs.ca, "info"});
    EXPECT_EQ(info.exit_code, 3) << info.output;
    ASSERT_TRUE(server.Stop(kStopTimeoutS, error)) << error;
  }
}

// Off loopback, mortard refuses to start unprotected, naming what would protect it; bad security
// options are refused likewise. (Nothing here listens off loopback.)
TEST_F(ServerSecurity, RefusesToListenOffLoopbackUnprotected) {
  const struct {
    std::vector<std::string> args;
    std::string says;
  } cases[] = {
      {{"--listen", "0.0.0.0:0"}, "neither TLS (--tls-cert, --tls-key) nor bearer tokens"},
      {{"--listen", "0.0.0.0:0", "--token-file", tokens_}, "in clear text"},
      {{"--listen", "[::]:0", "--token-file", tokens_, "--allow-insecure"}, "in clear text"},
      {{"--tls-cert", mesh_}, "--tls-cert and --tls-key go together"},
      {{"--tls-cert", mesh_, "--tls-key", mesh_}, "not a PEM file"},
      {{"--tls-client-ca", mesh_}, "--tls-client-ca needs --tls-cert"},
      {{"--token-file", dir_.File("none")}, "--token-file " + dir_.File("none")},
      {{"--token-file", dir_.File("short")}, "short:2: a token of 3 characters; at least 16"},
      {{"--token-file", dir_.File("blank")}, "no token in it"},
  };
  WriteFileBytes(dir_.File("short"), "# nothing\nabc\n");
  WriteFileBytes(dir_.File("blank"), "# nothing\n\n");
  for (const auto& c : cases) {
    std::vector<std::string> argv = MpiExec(TestNp());
    argv.insert(argv.end(), {ToolPath("mortard"), "--mesh", mesh_});
    if (c.args[0] != "--listen") argv.insert(argv.end(), {"--listen", "127.0.0.1:0"});
    argv.insert(argv.end(), c.args.begin(), c.args.end());
    const CommandResult r = RunCommand(argv, 60);
    EXPECT_FALSE(r.timed_out) << r.output;
    EXPECT_NE(r.exit_code, 0) << r.output;
    EXPECT_TRUE(Contains(r.output, c.says)) << r.output;
  }
}

}  // namespace
}  // namespace mortar::testing
