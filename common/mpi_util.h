// MPI plumbing shared by the partitioner and the server: return codes as absl::Status, agreement
// on failure across ranks, and typed collectives over 64-bit counts.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace mortar {

// Turns an MPI return code into a Status naming the call.
absl::Status MpiStatus(int rc, const char* what);

// MPI_Init_thread asking for `required`; fails (after finalising) if the library offers less.
absl::Status InitMpi(int* argc, char*** argv, int required);

// A duplicate of MPI_COMM_WORLD with MPI_ERRORS_RETURN, so MPI failures come back as values.
MPI_Comm DupWorldReturningErrors();

int CommRank(MPI_Comm comm);
int CommSize(MPI_Comm comm);

// Collective: this rank's place among the ranks of `comm` on its node (the ranks that can share
// memory, MPI_COMM_TYPE_SHARED): its rank there and how many they are.
struct NodePlace {
  int rank = 0;
  int ranks = 1;
};
absl::StatusOr<NodePlace> PlaceOnNode(MPI_Comm comm);

// This process's node as MPI names it (MPI_Get_processor_name: the host name); "?" if it can't.
std::string ProcessorName();
// Collective: every rank's ProcessorName(), in rank order ("?" for all if the gather fails).
std::vector<std::string> GatherProcessorNames(MPI_Comm comm);

// Collective: every rank passes its own status and every rank gets back the same answer, OK only
// if all ranks were OK, otherwise the error of the lowest failing rank, prefixed with that rank.
// This is the gate at the end of each phase that keeps one rank's failure from hanging the others.
absl::Status AgreeOnStatus(MPI_Comm comm, const absl::Status& local);

// Collective: rank 0's `s` on every rank.
absl::Status BroadcastString(MPI_Comm comm, std::string& s);
// Collective: every rank's `mine`, in rank order, on every rank.
absl::StatusOr<std::vector<std::string>> AllgatherStrings(MPI_Comm comm, const std::string& mine);

// Element-wise sum/min/max across ranks, in place.
absl::Status AllreduceSum(MPI_Comm comm, std::vector<uint64_t>& values);
absl::Status AllreduceMin(MPI_Comm comm, double* values, int count);
absl::Status AllreduceMax(MPI_Comm comm, double* values, int count);

}  // namespace mortar
