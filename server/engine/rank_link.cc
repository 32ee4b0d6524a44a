#include "server/engine/rank_link.h"

#include <limits>

#include "absl/strings/str_cat.h"
#include "common/mpi_util.h"
#include "common/status_macros.h"

namespace mortar::server {

RankLink::RankLink(MPI_Comm comm, WorkShelf& shelf, RankCounters& counters)
    : comm_(comm),
      rank_(CommRank(comm)),
      ranks_(CommSize(comm)),
      shelf_(shelf),
      counters_(counters) {}

absl::Status RankLink::Send(int dest, int tag, std::vector<char> buffer) {
  if (buffer.size() > size_t(std::numeric_limits<int>::max())) {
    return Invariant(absl::StrCat("a message of ", buffer.size(), " bytes"));
  }
  counters_.Sent(dest, buffer.size());
  sends_.push_back(PendingSend{MPI_REQUEST_NULL, std::move(buffer)});
  PendingSend& send = sends_.back();
  return MpiStatus(MPI_Isend(send.buffer.data(), static_cast<int>(send.buffer.size()), MPI_BYTE,
                             dest, tag, comm_, &send.request),
                   "MPI_Isend");
}

absl::StatusOr<bool> RankLink::TestSends() {
  bool progress = false;
  for (auto it = sends_.begin(); it != sends_.end();) {
    int done = 0;
    MORTAR_RETURN_IF_ERROR(MpiStatus(MPI_Test(&it->request, &done, MPI_STATUS_IGNORE), "MPI_Test"));
    if (done) {
      shelf_.Give(std::move(it->buffer));
      it = sends_.erase(it);
      progress = true;
    } else {
      ++it;
    }
  }
  return progress;
}

absl::Status RankLink::FlushSends() {
  while (!sends_.empty()) MORTAR_RETURN_IF_ERROR(TestSends().status());
  return absl::OkStatus();
}

absl::StatusOr<std::optional<RankLink::Message>> RankLink::Receive() {
  int flag = 0;
  MPI_Status status;
  MORTAR_RETURN_IF_ERROR(
      MpiStatus(MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, comm_, &flag, &status), "MPI_Iprobe"));
  if (!flag) return std::optional<Message>();
  int bytes = 0;
  MORTAR_RETURN_IF_ERROR(MpiStatus(MPI_Get_count(&status, MPI_BYTE, &bytes), "MPI_Get_count"));
  Message message{status.MPI_SOURCE, status.MPI_TAG,
                  shelf_.TakeForOverwrite<char>(static_cast<size_t>(bytes))};
  message.bytes.resize(static_cast<size_t>(bytes));
  MORTAR_RETURN_IF_ERROR(
      MpiStatus(MPI_Recv(message.bytes.data(), bytes, MPI_BYTE, status.MPI_SOURCE, status.MPI_TAG,
                         comm_, MPI_STATUS_IGNORE),
                "MPI_Recv"));
  counters_.Received(message.source, message.bytes.size());
  return std::optional<Message>(std::move(message));
}

}  // namespace mortar::server
