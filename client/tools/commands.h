// The facet and image subcommands of mortar-query: each adds its options to the app and returns
// the runner to call when it was chosen. Runners return mortar-query exit codes.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "CLI/CLI.hpp"
#include "client/client.h"
#include "client/tools/progress_bar.h"

namespace mortar::client {

// Exit codes, also listed in --help.
inline constexpr int kExitOk = 0;
inline constexpr int kExitWriteFailed = 1;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitServerError = 3;

// Prints "mortar-query: <kind> (<CODE>): message" and returns `code`.
int Fail(int code, const absl::Status& status);
// The exit code of a file query that streamed input to output: OK, or the failure of the side
// that failed (the input read, the output written, else the server).
int FileQueryExit(const absl::Status& status, bool source_failed, bool sink_failed);

using CommandRunner = std::function<int(Client& client, ProgressBar& bar)>;

// intersect-all's inputs, parsed by mortar_query.cc beside intersect's.
struct IntersectAllArgs {
  std::string rays_path, out_path, ray_text;
  uint32_t max_hits = 8;
  uint32_t columns = 0;  // the CSV's hit fields (a HitField mask)
};
int RunIntersectAll(Client& client, const IntersectAllArgs& args, ProgressBar& bar);

CommandRunner AddSkyviewCommand(CLI::App& app, CLI::App*& sub);
CommandRunner AddSunCommand(CLI::App& app, CLI::App*& sub);
CommandRunner AddRenderCommand(CLI::App& app, CLI::App*& sub);

}  // namespace mortar::client
