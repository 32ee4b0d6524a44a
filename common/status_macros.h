// Propagation macros for absl::Status / absl::StatusOr, used by every Mortar library.
#pragma once

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define MORTAR_CONCAT_INNER(a, b) a##b
#define MORTAR_CONCAT(a, b) MORTAR_CONCAT_INNER(a, b)

// Returns from the enclosing function if `expr` (an absl::Status) is not OK.
#define MORTAR_RETURN_IF_ERROR(expr)                  \
  do {                                                \
    ::absl::Status mortar_status_ = (expr);           \
    if (!mortar_status_.ok()) return mortar_status_;  \
  } while (0)

// `lhs = value of expr` for an absl::StatusOr expression, or returns its error.
#define MORTAR_ASSIGN_OR_RETURN(lhs, expr) \
  MORTAR_ASSIGN_OR_RETURN_IMPL(MORTAR_CONCAT(mortar_statusor_, __LINE__), lhs, expr)
#define MORTAR_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                 \
  if (!tmp.ok()) return std::move(tmp).status();     \
  lhs = std::move(tmp).value()
