// mortard under mpiexec as a child process of a test: start it on port 0, learn the port from its
// "listening on" line, wait for SERVING, stop it by SIGTERM to rank 0 (or to every rank), and
// never leave a process behind, whatever the test does.
#pragma once

#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include "client/client.h"

namespace mortar::testing {

struct ServerConfig {
  int np = 1;
  std::string mesh;
  uint64_t min_facets_per_chunk = 2000;
  std::string cache_dir;                 // empty: no --cache
  std::vector<std::string> extra_args;   // e.g. {"--max-batch-rays", "1000"}
  std::string listen = "127.0.0.1:0";
  std::string bind_to;                   // mpiexec --bind-to (replacing the test flags' own)
  double start_timeout_s = 120;          // for the port line and for SERVING
  // What Connect's clients carry (ClientOptions: TLS files, server name, token).
  std::string tls_ca, tls_cert, tls_key, tls_server_name, token;
};

class ServerProcess {
 public:
  // Logs and the pid file go to `work_dir`, which must exist and outlive the object.
  ServerProcess(ServerConfig config, std::string work_dir);
  // Kills every rank and mpiexec (SIGKILL) when still running.
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Starts mpiexec and waits for the port line; false with `error` (and the logs) on failure.
  bool Start(std::string& error);
  // Start, then connect a client and wait for SERVING.
  bool StartServing(std::string& error);

  // A new client on the server's address.
  std::unique_ptr<client::Client> Connect(double deadline_seconds = 0,
                                          uint64_t max_rays_per_message = 0) const;

  // SIGTERM to rank 0 (or every rank), then waits for mpiexec; SIGKILLs everything and returns
  // false after `timeout_s`.
  bool SignalRank0(int signo = 15);
  bool SignalAllRanks(int signo = 15);
  bool WaitForExit(double timeout_s, std::string& error);
  bool Stop(double timeout_s, std::string& error);  // SIGTERM to rank 0 + WaitForExit

  bool running() const { return pid_ > 0 && !exited_; }
  int exit_code() const { return exit_code_; }  // mpiexec's status (128+signal when killed)
  const std::string& address() const { return address_; }
  const std::string& pid_file() const { return pid_file_; }
  pid_t mpiexec_pid() const { return pid_; }
  // The ranks: children of mpiexec (np of them once started).
  std::vector<pid_t> RankPids() const;
  pid_t rank0_pid() const { return rank0_pid_; }
  client::Client& client() { return *client_; }

  std::string Stdout() const;
  std::string Stderr() const;
  std::string Logs() const;  // both, labelled, for failure messages

 private:
  bool Reap(bool block);
  void KillAll();

  ServerConfig config_;
  std::string work_dir_;
  std::string stdout_path_, stderr_path_, pid_file_;
  pid_t pid_ = -1;
  pid_t rank0_pid_ = -1;
  std::vector<pid_t> ranks_;  // remembered at start so that the destructor can kill them
  bool exited_ = false;
  int exit_code_ = -1;
  std::string address_;
  std::unique_ptr<client::Client> client_;
};

// mortard's path (MORTAR_BIN_DIR, else beside the test binary), and likewise any tool.
std::string ToolPath(const std::string& name);

// Writes a generated landscape to `path` (overwriting); aborts the test on failure.
struct LandscapeSpec {
  uint64_t grid = 40;
  uint64_t tiles_x = 1, tiles_y = 1;
  double vegetation = 1;
  double origin[3] = {0, 0, 0};
  uint64_t seed = 1;
  bool materials = true;  // the generator's soil, rock, bark and leaf (mesh version 2)
};
bool WriteLandscape(const LandscapeSpec& spec, const std::string& path, std::string& error);

// For a test environment's TearDown: stops the server by SIGTERM to rank 0 and expects a clean
// exit (status 0), with the logs on failure.
void ExpectCleanStop(ServerProcess& server);

}  // namespace mortar::testing
