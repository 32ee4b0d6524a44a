// Option registration that the subcommands of mortar-query share, so that the same kind of option
// reads the same way in each of them.
#pragma once

#include <string>
#include <vector>

#include "CLI/CLI.hpp"

namespace mortar::client {

// An option given as X,Y,Z: exactly three comma-separated numbers into `xyz`. The caller adds
// ->required() or ->capture_default_str().
CLI::Option* AddXyzOption(CLI::App& sub, const std::string& name, std::vector<double>& xyz,
                          const std::string& help);

}  // namespace mortar::client
