#include "common/mpi_util.h"


#include <climits>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace mortar {

absl::Status MpiStatus(int rc, const char* what) {
  if (rc == MPI_SUCCESS) return absl::OkStatus();
  char text[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, text, &len);
  return absl::InternalError(absl::StrCat(what, " failed: ", std::string(text, len)));
}

absl::Status InitMpi(int* argc, char*** argv, int required) {
  int provided = MPI_THREAD_SINGLE;
  if (int rc = MPI_Init_thread(argc, argv, required, &provided); rc != MPI_SUCCESS) {
    return MpiStatus(rc, "MPI_Init_thread");
  }
  if (provided < required) {
    MPI_Finalize();
    return absl::FailedPreconditionError(absl::StrCat(
        "MPI provides thread level ", provided, " but Mortar needs ", required));
  }
  return absl::OkStatus();
}

MPI_Comm DupWorldReturningErrors() {
  MPI_Comm comm;
  MPI_Comm_dup(MPI_COMM_WORLD, &comm);
  MPI_Comm_set_errhandler(comm, MPI_ERRORS_RETURN);
  return comm;
}

int CommRank(MPI_Comm comm) {
  int r = 0;
  MPI_Comm_rank(comm, &r);
  return r;
}

int CommSize(MPI_Comm comm) {
  int s = 1;
  MPI_Comm_size(comm, &s);
  return s;
}

absl::StatusOr<NodePlace> PlaceOnNode(MPI_Comm comm) {
  MPI_Comm node;
  const int rc =
      MPI_Comm_split_type(comm, MPI_COMM_TYPE_SHARED, CommRank(comm), MPI_INFO_NULL, &node);
  if (rc != MPI_SUCCESS) return MpiStatus(rc, "MPI_Comm_split_type");
  const NodePlace place{CommRank(node), CommSize(node)};
  MPI_Comm_free(&node);
  return place;
}

std::string ProcessorName() {
  char name[MPI_MAX_PROCESSOR_NAME] = {};
  int length = 0;
  if (MPI_Get_processor_name(name, &length) != MPI_SUCCESS || length <= 0) return "?";
  return std::string(name, static_cast<size_t>(length));
}

std::vector<std::string> GatherProcessorNames(MPI_Comm comm) {
  const int ranks = CommSize(comm);
  std::vector<char> mine(MPI_MAX_PROCESSOR_NAME, '\0');
  const std::string name = ProcessorName();
  name.copy(mine.data(), mine.size() - 1);
  std::vector<char> all(static_cast<size_t>(ranks) * MPI_MAX_PROCESSOR_NAME, '\0');
  if (MPI_Allgather(mine.data(), MPI_MAX_PROCESSOR_NAME, MPI_CHAR, all.data(),
                    MPI_MAX_PROCESSOR_NAME, MPI_CHAR, comm) != MPI_SUCCESS) {
    return std::vector<std::string>(static_cast<size_t>(ranks), "?");
  }
  std::vector<std::string> names;
  for (int r = 0; r < ranks; ++r) {
    names.emplace_back(all.data() + static_cast<size_t>(r) * MPI_MAX_PROCESSOR_NAME);
  }
  return names;
}

absl::Status AgreeOnStatus(MPI_Comm comm, const absl::Status& local) {
  const int rank = CommRank(comm);
  int mine = local.ok() ? INT_MAX : rank, first = INT_MAX;
  if (int rc = MPI_Allreduce(&mine, &first, 1, MPI_INT, MPI_MIN, comm); rc != MPI_SUCCESS) {
    return MpiStatus(rc, "MPI_Allreduce (status agreement)");
  }
  if (first == INT_MAX) return absl::OkStatus();
  // The failing rank's code and message reach every rank, so all of them report the same cause.
  std::string message = rank == first ? std::string(local.message()) : std::string();
  int header[2] = {static_cast<int>(local.code()), static_cast<int>(message.size())};
  MPI_Bcast(header, 2, MPI_INT, first, comm);
  message.resize(static_cast<size_t>(header[1]));
  MPI_Bcast(message.data(), header[1], MPI_CHAR, first, comm);
  const auto code = static_cast<absl::StatusCode>(header[0]);
  if (CommSize(comm) == 1) return absl::Status(code, message);
  return absl::Status(code, absl::StrCat("rank ", first, ": ", message));
}

absl::Status AllreduceSum(MPI_Comm comm, std::vector<uint64_t>& values) {
  // Counts past INT_MAX elements go in pieces.
  constexpr size_t kPiece = size_t{1} << 28;
  for (size_t at = 0; at < values.size(); at += kPiece) {
    const int n = static_cast<int>(std::min(kPiece, values.size() - at));
    int rc = MPI_Allreduce(MPI_IN_PLACE, values.data() + at, n, MPI_UINT64_T, MPI_SUM, comm);
    if (rc != MPI_SUCCESS) return MpiStatus(rc, "MPI_Allreduce (sum)");
  }
  return absl::OkStatus();
}

absl::Status AllreduceMin(MPI_Comm comm, double* values, int count) {
  return MpiStatus(MPI_Allreduce(MPI_IN_PLACE, values, count, MPI_DOUBLE, MPI_MIN, comm),
                   "MPI_Allreduce (min)");
}

absl::Status AllreduceMax(MPI_Comm comm, double* values, int count) {
  return MpiStatus(MPI_Allreduce(MPI_IN_PLACE, values, count, MPI_DOUBLE, MPI_MAX, comm),
                   "MPI_Allreduce (max)");
}

absl::Status BroadcastString(MPI_Comm comm, std::string& s) {
  int len = static_cast<int>(s.size());
  MORTAR_RETURN_IF_ERROR(MpiStatus(MPI_Bcast(&len, 1, MPI_INT, 0, comm), "MPI_Bcast"));
  s.resize(static_cast<size_t>(len));
  return MpiStatus(MPI_Bcast(s.data(), len, MPI_CHAR, 0, comm), "MPI_Bcast");
}

absl::StatusOr<std::vector<std::string>> AllgatherStrings(MPI_Comm comm, const std::string& mine) {
  const int ranks = CommSize(comm);
  std::vector<int> lengths(static_cast<size_t>(ranks));
  int length = static_cast<int>(mine.size());
  MORTAR_RETURN_IF_ERROR(MpiStatus(
      MPI_Allgather(&length, 1, MPI_INT, lengths.data(), 1, MPI_INT, comm), "MPI_Allgather"));
  std::vector<int> offsets(static_cast<size_t>(ranks), 0);
  for (size_t r = 1; r < offsets.size(); ++r) offsets[r] = offsets[r - 1] + lengths[r - 1];
  std::string all(static_cast<size_t>(offsets.back() + lengths.back()), '\0');
  MORTAR_RETURN_IF_ERROR(MpiStatus(MPI_Allgatherv(mine.data(), length, MPI_CHAR, all.data(),
                                                  lengths.data(), offsets.data(), MPI_CHAR, comm),
                                   "MPI_Allgatherv"));
  std::vector<std::string> out;
  for (size_t r = 0; r < offsets.size(); ++r) out.push_back(all.substr(offsets[r], lengths[r]));
  return out;
}

}  // namespace mortar
