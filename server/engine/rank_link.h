// This rank's MPI traffic for the engine thread (the only thread that calls MPI): nonblocking
// sends, each buffer owned by its pending send until it completes and then given back to the
// shelf, and the messages waiting, received one at a time into a buffer from the shelf. Every
// message in and out is counted (RankCounters).
#pragma once

#include <mpi.h>

#include <list>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/engine/job_rounds.h"
#include "server/engine/rank_counters.h"

namespace mortar::server {

class RankLink {
 public:
  // `counters` must outlive the link.
  RankLink(MPI_Comm comm, WorkShelf& shelf, RankCounters& counters);

  int rank() const { return rank_; }
  int ranks() const { return ranks_; }

  // A buffer to pack a message of `bytes` into (which resizes it): one a completed send or a
  // handled message left, or a new one.
  std::vector<char> TakeBuffer(size_t bytes) { return shelf_.TakeForOverwrite<char>(bytes); }
  // Sends `buffer` to `dest` (MPI_Isend); it lives until the send completes.
  absl::Status Send(int dest, int tag, std::vector<char> buffer);
  // Completes the sends that are done, their buffers going back to the shelf; whether any was.
  absl::StatusOr<bool> TestSends();
  // Waits (polling) until every send has completed.
  absl::Status FlushSends();
  bool sending() const { return !sends_.empty(); }

  struct Message {
    int source = 0;
    int tag = 0;
    std::vector<char> bytes;
  };
  // The next message waiting from any rank, or none.
  absl::StatusOr<std::optional<Message>> Receive();
  // A handled message's buffer goes back to the shelf.
  void Done(Message& message) { shelf_.Give(std::move(message.bytes)); }

 private:
  struct PendingSend {
    MPI_Request request;
    std::vector<char> buffer;
  };

  const MPI_Comm comm_;
  const int rank_, ranks_;
  WorkShelf& shelf_;
  RankCounters& counters_;
  std::list<PendingSend> sends_;
};

}  // namespace mortar::server
