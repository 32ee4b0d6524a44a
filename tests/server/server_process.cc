#include "tests/server/server_process.h"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include "mesh/landscape.h"
#include "tests/common/test_support.h"

namespace mortar::testing {
namespace {

namespace fs = std::filesystem;

// gRPC's fork handlers (on by default) sometimes left a channel made after forking mpiexec
// never connecting (3 of 4 starts in the benchmark); nothing here forks a process that uses gRPC
// itself, so they are not needed. Read at gRPC's first use, which comes after static init.
[[maybe_unused]] const bool kNoGrpcForkSupport = [] {
  ::setenv("GRPC_ENABLE_FORK_SUPPORT", "false", 0);
  return true;
}();
using Clock = std::chrono::steady_clock;

std::string ReadOrEmpty(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

std::string ToolPath(const std::string& name) {
  std::string path = BinDir() + "/" + name;
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    path = (fs::read_symlink("/proc/self/exe", ec).parent_path() / name).string();
  }
  return path;
}

bool WriteLandscape(const LandscapeSpec& spec, const std::string& path, std::string& error) {
  mesh::LandscapeOptions o;
  o.grid = spec.grid;
  o.tiles_x = spec.tiles_x;
  o.tiles_y = spec.tiles_y;
  o.vegetation = spec.vegetation;
  o.origin = {spec.origin[0], spec.origin[1], spec.origin[2]};
  o.seed = spec.seed;
  o.materials = spec.materials;
  const absl::Status st = mesh::GenerateLandscape(o, path, /*overwrite=*/true);
  if (!st.ok()) error = st.ToString();
  return st.ok();
}

ServerProcess::ServerProcess(ServerConfig config, std::string work_dir)
    : config_(std::move(config)), work_dir_(std::move(work_dir)) {
  static int serial = 0;
  // The pid too: forked processes (the benchmark's) would otherwise reuse one another's logs.
  const std::string stem =
      work_dir_ + "/mortard-" + std::to_string(::getpid()) + "-" + std::to_string(++serial);
  stdout_path_ = stem + ".out";
  stderr_path_ = stem + ".err";
  pid_file_ = stem + ".pid";
}

ServerProcess::~ServerProcess() {
  client_.reset();
  if (running()) KillAll();
}

void ServerProcess::KillAll() {
  // The ranks first: killing mpiexec alone may orphan them.
  for (pid_t r : ranks_) ::kill(r, SIGKILL);
  for (pid_t r : RankPids()) ::kill(r, SIGKILL);
  ::kill(-pid_, SIGKILL);
  ::kill(pid_, SIGKILL);
  Reap(/*block=*/true);
}

bool ServerProcess::Reap(bool block) {
  if (pid_ <= 0 || exited_) return true;
  int status = 0;
  const pid_t r = ::waitpid(pid_, &status, block ? 0 : WNOHANG);
  if (r != pid_) return false;
  exited_ = true;
  exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return true;
}

bool ServerProcess::Start(std::string& error) {
  std::vector<std::string> argv = MpiExec(config_.np);
  if (!config_.bind_to.empty()) {
    auto flag = std::find(argv.begin(), argv.end(), "--bind-to");
    if (flag != argv.end() && flag + 1 != argv.end()) {
      flag[1] = config_.bind_to;
    } else {
      argv.insert(argv.end(), {"--bind-to", config_.bind_to});
    }
  }
  argv.insert(argv.end(), {ToolPath("mortard"), "--mesh", config_.mesh, "--min-facets-per-chunk",
                           std::to_string(config_.min_facets_per_chunk), "--listen",
                           config_.listen, "--pid-file", pid_file_});
  if (!config_.cache_dir.empty()) argv.insert(argv.end(), {"--cache", config_.cache_dir});
  argv.insert(argv.end(), config_.extra_args.begin(), config_.extra_args.end());

  const pid_t pid = ::fork();
  if (pid < 0) {
    error = "fork failed";
    return false;
  }
  if (pid == 0) {
    ::setpgid(0, 0);
    const int out = ::open(stdout_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(stderr_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int in = ::open("/dev/null", O_RDONLY);
    if (out < 0 || err < 0 || in < 0) ::_exit(126);
    ::dup2(in, 0);
    ::dup2(out, 1);
    ::dup2(err, 2);
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    ::execvp(args[0], args.data());
    ::_exit(127);
  }
  ::setpgid(pid, pid);
  pid_ = pid;

  // The port line comes once rank 0 has bound; a start-up failure ends mpiexec instead.
  static const std::regex kListening(R"(mortard: listening on (\S+:(\d+)))");
  const auto t0 = Clock::now();
  for (;;) {
    std::smatch m;
    const std::string out = Stdout();
    if (std::regex_search(out, m, kListening)) {
      address_ = m[1].str();
      break;
    }
    if (Reap(false)) {
      error = "mortard exited with status " + std::to_string(exit_code_) +
              " before listening\n" + Logs();
      return false;
    }
    if (SecondsSince(t0) > config_.start_timeout_s) {
      error = "no 'listening on' line after " + std::to_string(config_.start_timeout_s) + " s\n" +
              Logs();
      KillAll();
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  // The pid file is written before rank 0 listens; the ranks are mpiexec's children.
  rank0_pid_ = static_cast<pid_t>(std::atol(ReadOrEmpty(pid_file_).c_str()));
  while (RankPids().size() < static_cast<size_t>(config_.np) &&
         SecondsSince(t0) < config_.start_timeout_s) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ranks_ = RankPids();
  if (ranks_.size() != static_cast<size_t>(config_.np)) {
    error = "expected " + std::to_string(config_.np) + " rank processes, found " +
            std::to_string(ranks_.size());
    return false;
  }
  return true;
}

bool ServerProcess::StartServing(std::string& error) {
  if (!Start(error)) return false;
  client_ = Connect();
  if (client_ == nullptr) {
    error = "cannot create a client for " + address_;
    return false;
  }
  const auto t0 = Clock::now();
  // In short slices, so that a server that died while loading fails the start at once.
  for (;;) {
    const absl::Status st = client_->WaitForServing(1.0);
    if (st.ok()) break;
    if (Reap(false) || SecondsSince(t0) > config_.start_timeout_s) {
      error = "not SERVING (mpiexec " + std::string(exited_ ? "exited " + std::to_string(exit_code_)
                                                           : "still running") +
              "): " + st.ToString() + "\n" + Logs();
      if (!exited_) KillAll();
      return false;
    }
  }
  std::fprintf(stderr, "[server_process] np=%d %s serving after %.2f s more\n", config_.np,
               address_.c_str(), SecondsSince(t0));
  return true;
}

std::unique_ptr<client::Client> ServerProcess::Connect(double deadline_seconds,
                                                       uint64_t max_rays_per_message) const {
  client::ClientOptions options;
  options.target = address_;
  options.deadline_seconds = deadline_seconds;
  options.max_rays_per_message = max_rays_per_message;
  options.tls_ca = config_.tls_ca;
  options.tls_cert = config_.tls_cert;
  options.tls_key = config_.tls_key;
  options.tls_server_name = config_.tls_server_name;
  options.token = config_.token;
  absl::StatusOr<std::unique_ptr<client::Client>> c = client::Client::Connect(options);
  return c.ok() ? std::move(*c) : nullptr;
}

std::vector<pid_t> ServerProcess::RankPids() const {
  std::vector<pid_t> pids;
  if (pid_ <= 0 || exited_) return pids;
  std::error_code ec;
  for (const auto& task : fs::directory_iterator("/proc/" + std::to_string(pid_) + "/task", ec)) {
    std::istringstream in(ReadOrEmpty((task.path() / "children").string()));
    pid_t p;
    while (in >> p) pids.push_back(p);
  }
  return pids;
}

bool ServerProcess::SignalRank0(int signo) {
  return rank0_pid_ > 0 && running() && ::kill(rank0_pid_, signo) == 0;
}

bool ServerProcess::SignalAllRanks(int signo) {
  bool ok = running() && !ranks_.empty();
  for (pid_t r : ranks_) ok = ::kill(r, signo) == 0 && ok;
  return ok;
}

bool ServerProcess::WaitForExit(double timeout_s, std::string& error) {
  const auto t0 = Clock::now();
  while (!Reap(false)) {
    if (SecondsSince(t0) > timeout_s) {
      error = "mpiexec still running " + std::to_string(timeout_s) + " s after the stop\n" +
              Logs();
      KillAll();
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

bool ServerProcess::Stop(double timeout_s, std::string& error) {
  client_.reset();
  if (!running()) {
    error = "not running (status " + std::to_string(exit_code_) + ")\n" + Logs();
    return false;
  }
  if (!SignalRank0()) {
    error = "cannot signal rank 0 (pid " + std::to_string(rank0_pid_) + ")";
    KillAll();
    return false;
  }
  return WaitForExit(timeout_s, error);
}

std::string ServerProcess::Stdout() const { return ReadOrEmpty(stdout_path_); }
std::string ServerProcess::Stderr() const { return ReadOrEmpty(stderr_path_); }
std::string ServerProcess::Logs() const {
  return "--- mortard stdout ---\n" + Stdout() + "--- mortard stderr ---\n" + Stderr();
}

void ExpectCleanStop(ServerProcess& server) {
  std::string error;
  EXPECT_TRUE(server.Stop(60, error)) << error;
  EXPECT_EQ(server.exit_code(), 0) << server.Logs();
}

}  // namespace mortar::testing
