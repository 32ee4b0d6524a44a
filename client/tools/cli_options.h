// Option registration that the subcommands of mortar-query share, so that the same kind of option
// reads the same way in each of them.
#pragma once

#include <string>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"

namespace mortar::client {

// An option given as X,Y,Z: exactly three comma-separated numbers into `xyz`. The caller adds
// ->required() or ->capture_default_str().
CLI::Option* AddXyzOption(CLI::App& sub, const std::string& name, std::vector<double>& xyz,
                          const std::string& help);

// --server's gateways: HOST:PORT entries separated by commas, blanks around them (and the line
// end of `--server "$(cat mortard.address)"`) ignored. INVALID_ARGUMENT names an empty entry or
// one given twice.
absl::StatusOr<std::vector<std::string>> ParseServerList(const std::string& text);

}  // namespace mortar::client
