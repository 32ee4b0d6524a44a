// The gateway plan's pure parts: --listen parsed, the gateways each mode picks, and
// --advertise-host's patterns with their refusals.
#include "server/startup/gateway_plan.h"

#include <gtest/gtest.h>

namespace mortar::server {
namespace {

TEST(GatewayPlan, ListenSplitsAtTheLastColonAndRefusesAMissingPort) {
  absl::StatusOr<HostPort> v4 = ParseListen("0.0.0.0:50051");
  ASSERT_TRUE(v4.ok());
  EXPECT_EQ(v4->host, "0.0.0.0");
  EXPECT_EQ(v4->port, 50051);
  absl::StatusOr<HostPort> v6 = ParseListen("[::]:0");
  ASSERT_TRUE(v6.ok());
  EXPECT_EQ(v6->host, "[::]");
  EXPECT_EQ(v6->port, 0);
  for (const char* bad : {"localhost", ":50051", "host:", "host:port", "host:70000", "host:-1"}) {
    absl::StatusOr<HostPort> got = ParseListen(bad);
    ASSERT_FALSE(got.ok()) << bad;
    EXPECT_NE(got.status().message().find("--listen"), std::string::npos) << got.status();
  }
  EXPECT_TRUE(IsWildcardHost("0.0.0.0"));
  EXPECT_TRUE(IsWildcardHost("[::]"));
  EXPECT_FALSE(IsWildcardHost("127.0.0.1"));
}

TEST(GatewayPlan, EachModePicksItsRanks) {
  const std::vector<std::string> hosts = {"a", "a", "b", "b", "c"};
  EXPECT_EQ(ChooseGateways("rank0", hosts), (std::vector<int>{0}));
  EXPECT_EQ(ChooseGateways("node", hosts), (std::vector<int>{0, 2, 4}));
  EXPECT_EQ(ChooseGateways("all", hosts), (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ(ChooseGateways("node", {"a", "a", "a"}), (std::vector<int>{0})) << "one host";
  // Ranks need not be placed host by host: the lowest rank on each host serves.
  EXPECT_EQ(ChooseGateways("node", {"a", "b", "a", "b"}), (std::vector<int>{0, 1}));
}

TEST(GatewayPlan, AdvertiseHostExpandsHostNameAndAddressWithinACidr) {
  const std::vector<std::string> addresses = {"127.0.0.1", "10.77.0.3", "192.168.1.9"};
  EXPECT_EQ(*ExpandAdvertiseHost("{host}", "mortar-h3", addresses), "mortar-h3");
  EXPECT_EQ(*ExpandAdvertiseHost("{host}.cluster.example", "n7", addresses), "n7.cluster.example");
  EXPECT_EQ(*ExpandAdvertiseHost("{ip:10.77.0.0/24}", "n", addresses), "10.77.0.3");
  EXPECT_EQ(*ExpandAdvertiseHost("{ip:192.168.0.0/16}", "n", addresses), "192.168.1.9");
  EXPECT_EQ(*ExpandAdvertiseHost("{ip:0.0.0.0/0}", "n", addresses), "127.0.0.1");
  EXPECT_EQ(*ExpandAdvertiseHost("gw.example", "n", addresses), "gw.example");
}

TEST(GatewayPlan, AdvertiseHostRefusalsNameTheOptionAndTheProblem) {
  const std::vector<std::string> addresses = {"127.0.0.1", "10.77.0.3"};
  struct Case {
    const char* pattern;
    const char* says;
  };
  for (const Case& c :
       {Case{"{ip:10.9.0.0/16}",
             "no address within 10.9.0.0/16 (it has "
             "127.0.0.1, 10.77.0.3)"},
        Case{"{ip:10.77.0.0}", "not an IPv4 CIDR"}, Case{"{ip:10.77.0.0/33}", "not an IPv4 CIDR"},
        Case{"{ip:fe80::/10}", "not an IPv4 address"},
        Case{"{ip:10.77.0.0/24", "without its '}'"}}) {
    absl::StatusOr<std::string> got = ExpandAdvertiseHost(c.pattern, "n", addresses);
    ASSERT_FALSE(got.ok()) << c.pattern;
    EXPECT_NE(got.status().message().find("--advertise-host"), std::string::npos) << got.status();
    EXPECT_NE(got.status().message().find(c.says), std::string::npos) << got.status();
  }
}

}  // namespace
}  // namespace mortar::server
