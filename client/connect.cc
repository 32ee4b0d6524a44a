// Client::Connect and the calls about the server rather than rays: its channels (one per
// gateway), health, SceneInfo and statistics.
#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/channel_arguments.h>

#include <algorithm>
#include <chrono>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/client.h"
#include "client/gateway_pool.h"
#include "client/grpc_status.h"
#include "client/rpc_messages.h"
#include "common/file_io.h"
#include "common/status_macros.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace mortar::client {
namespace {

constexpr int kMaxMessageBytes = 1 << 30;

std::chrono::system_clock::time_point After(double seconds) {
  return std::chrono::system_clock::now() +
         std::chrono::microseconds(static_cast<int64_t>(seconds * 1e6));
}

// TLS credentials when the options name a CA, else insecure ones.
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ChannelCredentials(
    const ClientOptions& options, grpc::ChannelArguments& args) {
  if (options.tls_ca.empty()) {
    if (!options.tls_cert.empty() || !options.tls_key.empty() || !options.tls_server_name.empty()) {
      return absl::InvalidArgumentError(
          "a client certificate or TLS server name without a CA: give the CA (--tls-ca) too");
    }
    return grpc::InsecureChannelCredentials();
  }
  if (options.tls_cert.empty() != options.tls_key.empty()) {
    return absl::InvalidArgumentError(
        "a client certificate needs its key and the key its certificate: give both");
  }
  grpc::SslCredentialsOptions ssl;
  MORTAR_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadPemFile(options.tls_ca, "TLS CA"));
  if (!options.tls_cert.empty()) {
    MORTAR_ASSIGN_OR_RETURN(ssl.pem_cert_chain,
                            ReadPemFile(options.tls_cert, "client certificate"));
    MORTAR_ASSIGN_OR_RETURN(ssl.pem_private_key, ReadPemFile(options.tls_key, "client key"));
  }
  if (!options.tls_server_name.empty()) {
    args.SetSslTargetNameOverride(options.tls_server_name);
  }
  return grpc::SslCredentials(ssl);
}

grpc::ChannelArguments ChannelArguments() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessageBytes);
  args.SetMaxSendMessageSize(kMaxMessageBytes);
  // A client started with (or before) its server should not sit out long reconnect backoffs.
  // Not GRPC_ARG_MIN_RECONNECT_BACKOFF_MS: gRPC also takes it as the timeout of each connection
  // attempt, and at 100 ms a loaded server's handshake failed calls with UNAVAILABLE.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  // During a call, a server that went silent (its host or its network gone) is noticed within
  // 7 s instead of the kernel's TCP timeout: a ping every 4 s, 3 s for its answer, and pings go
  // on while nothing else can be sent (gRPC stops after 2 such pings by default). mortard
  // answers pings at any rate.
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 4000);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 3000);
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  return args;
}

// The gateways the options name: `target` alone, or `targets`, each given once.
absl::StatusOr<std::vector<std::string>> Targets(const ClientOptions& options) {
  if (!options.target.empty() && !options.targets.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ClientOptions: both target ('", options.target, "') and targets (", options.targets.size(),
        " of them) are set: give one gateway as target or several as targets, not both"));
  }
  if (options.targets.empty()) {
    if (options.target.empty()) {
      return absl::InvalidArgumentError(
          "no server target given: set ClientOptions.target or ClientOptions.targets");
    }
    return std::vector<std::string>{options.target};
  }
  for (size_t i = 0; i < options.targets.size(); ++i) {
    if (options.targets[i].empty()) {
      return absl::InvalidArgumentError(absl::StrCat("ClientOptions.targets[", i, "] is empty"));
    }
    for (size_t j = 0; j < i; ++j) {
      if (options.targets[j] == options.targets[i]) {
        return absl::InvalidArgumentError(absl::StrCat("ClientOptions.targets: '",
                                                       options.targets[i], "' is given twice (", j,
                                                       " and ", i, ")"));
      }
    }
  }
  return options.targets;
}

// One health check of `channel`: OK when SERVING, else what was seen.
absl::Status CheckHealth(const std::shared_ptr<grpc::Channel>& channel, const std::string& token,
                         double timeout_seconds) {
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
  context.set_deadline(After(std::clamp(timeout_seconds, 0.05, 1.0)));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = health->Check(&context, request, &response);
  if (!status.ok()) {
    return absl::UnavailableError(absl::StrCat(
        absl::StatusCodeToString(ToAbslStatus(status).code()), ": ", status.error_message()));
  }
  if (response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
    return absl::OkStatus();
  }
  return absl::UnavailableError(
      absl::StrCat("health status ",
                   grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status())));
}

}  // namespace

absl::StatusOr<std::string> ReadClientToken(const std::string& path) {
  absl::StatusOr<std::string> text = ReadWholeFile(path);
  if (!text.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("token file ", path, ": ", text.status().message()));
  }
  for (absl::string_view line : absl::StrSplit(*text, '\n')) {
    line = absl::StripAsciiWhitespace(line);
    if (!line.empty() && line.front() != '#') return std::string(line);
  }
  return absl::InvalidArgumentError(absl::StrCat("token file ", path, ": no token in it"));
}

absl::StatusOr<std::unique_ptr<Client>> Client::Connect(const ClientOptions& options) {
  MORTAR_ASSIGN_OR_RETURN(std::vector<std::string> targets, Targets(options));
  if (options.max_in_flight < 1) {
    return absl::InvalidArgumentError("max_in_flight must be at least 1");
  }
  MORTAR_RETURN_IF_ERROR(ValidClientHitFields(options.hit_fields));
  grpc::ChannelArguments args = ChannelArguments();
  MORTAR_ASSIGN_OR_RETURN(std::shared_ptr<grpc::ChannelCredentials> credentials,
                          ChannelCredentials(options, args));
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  for (const std::string& target : targets) {
    channels.push_back(grpc::CreateCustomChannel(target, credentials, args));
    if (channels.back() == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat("cannot create a channel to ", target));
    }
  }
  auto pool = std::make_unique<GatewayPool>(std::move(targets), std::move(channels),
                                            options.deadline_seconds, options.token);
  return std::unique_ptr<Client>(new Client(options, std::move(pool)));
}

Client::Client(ClientOptions options, std::unique_ptr<GatewayPool> pool)
    : options_(std::move(options)), pool_(std::move(pool)) {}

Client::~Client() = default;

absl::Status Client::WaitForServing(double timeout_seconds) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::microseconds(static_cast<int64_t>(timeout_seconds * 1e6));
  const size_t n = pool_->size();
  std::vector<std::string> last(n, "no answer");
  std::vector<bool> serving(n, false);
  for (;;) {
    size_t waiting = 0;
    for (size_t i = 0; i < n; ++i) {
      if (serving[i]) continue;
      const absl::Status s = CheckHealth(pool_->channel(i), pool_->token(), timeout_seconds);
      serving[i] = s.ok();
      if (!s.ok()) last[i] = std::string(s.message()), ++waiting;
    }
    if (waiting == 0) return absl::OkStatus();
    if (std::chrono::steady_clock::now() >= deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  std::vector<std::string> not_serving, seen;
  for (size_t i = 0; i < n; ++i) {
    if (serving[i]) continue;
    not_serving.push_back(pool_->gateways().target(i));
    seen.push_back(n == 1 ? last[i] : absl::StrCat(pool_->gateways().target(i), ": ", last[i]));
  }
  return absl::DeadlineExceededError(absl::StrCat(
      not_serving.size() == 1 ? "server " : "servers ", absl::StrJoin(not_serving, ", "),
      " not SERVING after ", timeout_seconds, " s; last seen: ", absl::StrJoin(seen, "; ")));
}

absl::StatusOr<v1::SceneInfo> Client::GetSceneInfo() {
  v1::SceneInfo info;
  MORTAR_RETURN_IF_ERROR(pool_->Unary("GetSceneInfo", 0, [&](auto& stub, auto& context) {
    info.Clear();
    return stub.GetSceneInfo(&context, {}, &info);
  }));
  return info;
}

absl::StatusOr<v1::ServerStats> Client::GetStats() {
  v1::ServerStats stats;
  MORTAR_RETURN_IF_ERROR(pool_->Unary("GetStats", 0, [&](auto& stub, auto& context) {
    stats.Clear();
    return stub.GetStats(&context, {}, &stats);
  }));
  return stats;
}

}  // namespace mortar::client
