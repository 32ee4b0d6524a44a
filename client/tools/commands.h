// The facet and image subcommands of mortar-query: each adds its options to the app and returns
// the runner to call when it was chosen. Runners return mortar-query exit codes.
#pragma once

#include <functional>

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

using CommandRunner = std::function<int(Client& client, ProgressBar& bar)>;

CommandRunner AddSkyviewCommand(CLI::App& app, CLI::App*& sub);
CommandRunner AddSunCommand(CLI::App& app, CLI::App*& sub);
CommandRunner AddRenderCommand(CLI::App& app, CLI::App*& sub);

}  // namespace mortar::client
