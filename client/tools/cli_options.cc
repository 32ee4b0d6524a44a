#include "client/tools/cli_options.h"

namespace mortar::client {

CLI::Option* AddXyzOption(CLI::App& sub, const std::string& name, std::vector<double>& xyz,
                          const std::string& help) {
  return sub.add_option(name, xyz, help)->delimiter(',')->expected(3);
}

}  // namespace mortar::client
