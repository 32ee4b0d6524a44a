// grpc::Status as absl::Status. The numeric codes of the two are the same canonical set, so the
// code and the message cross unchanged.
#pragma once

#include <grpcpp/support/status.h>

#include "absl/status/status.h"

namespace mortar::client {

absl::Status ToAbslStatus(const grpc::Status& status);

}  // namespace mortar::client
