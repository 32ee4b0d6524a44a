#include "client/tools/cli_options.h"

#include <algorithm>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace mortar::client {

CLI::Option* AddXyzOption(CLI::App& sub, const std::string& name, std::vector<double>& xyz,
                          const std::string& help) {
  return sub.add_option(name, xyz, help)->delimiter(',')->expected(3);
}

absl::StatusOr<std::vector<std::string>> ParseServerList(const std::string& text) {
  std::vector<std::string> servers;
  for (absl::string_view entry : absl::StrSplit(text, ',')) {
    entry = absl::StripAsciiWhitespace(entry);
    if (entry.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("--server '", text, "': entry ",
                                                     servers.size() + 1,
                                                     " is empty: give HOST:PORT[,HOST:PORT...]"));
    }
    if (std::find(servers.begin(), servers.end(), entry) != servers.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--server '", text, "': ", entry, " is given twice"));
    }
    servers.emplace_back(entry);
  }
  return servers;
}

}  // namespace mortar::client
