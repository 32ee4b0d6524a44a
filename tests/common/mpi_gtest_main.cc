// The one main of Mortar's MPI GoogleTest binaries (run under mpiexec -n P by CTest): every rank
// runs every test, and every rank exits non-zero if a test failed on any rank.
//
// Only rank 0 prints GoogleTest's usual report (and writes --gtest_output), so P ranks don't
// interleave P copies of it. The other ranks print only their failed assertions, prefixed with
// the rank, since a failure seen by rank 2 alone would otherwise be invisible.
// MORTAR_TEST_ALL_RANKS=1 keeps the full report on every rank.
#include <gtest/gtest.h>
#include <mpi.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace {

// Prints failed assertions only, each line prefixed with the rank.
class RankFailurePrinter : public ::testing::EmptyTestEventListener {
 public:
  explicit RankFailurePrinter(int rank) : rank_(rank) {}

  // The test's name is kept from OnTestStart: UnitTest::current_test_info() would take the lock
  // GoogleTest holds while it reports a part result, and deadlock.
  void OnTestStart(const ::testing::TestInfo& test) override {
    test_ = std::string(test.test_suite_name()) + "." + test.name();
  }

  void OnTestPartResult(const ::testing::TestPartResult& result) override {
    if (!result.failed()) return;
    std::fprintf(stderr, "[rank %d] %s: %s:%d: Failure\n%s\n", rank_, test_.c_str(),
                 result.file_name() ? result.file_name() : "?", result.line_number(),
                 result.message());
    std::fflush(stderr);
  }

 private:
  int rank_;
  std::string test_ = "(outside a test)";
};

bool AllRanksPrint() {
  const char* v = std::getenv("MORTAR_TEST_ALL_RANKS");
  return v != nullptr && std::string(v) == "1";
}

}  // namespace

int main(int argc, char** argv) {
  // The tests call MPI from the main thread only; FUNNELED is what the Mortar tools ask for.
  int provided = MPI_THREAD_SINGLE;
  if (MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS) {
    std::fprintf(stderr, "MPI_Init_thread failed\n");
    return 1;
  }
  int rank = 0, ranks = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &ranks);
  if (provided < MPI_THREAD_FUNNELED) {
    // Every rank gets the same level from one library, so every rank refuses together.
    if (rank == 0) {
      std::fprintf(stderr, "MPI provides thread level %d, the tests need MPI_THREAD_FUNNELED\n",
                   provided);
    }
    MPI_Finalize();
    return 1;
  }

  ::testing::InitGoogleTest(&argc, argv);
  if (rank != 0 && !AllRanksPrint()) {
    ::testing::TestEventListeners& listeners = ::testing::UnitTest::GetInstance()->listeners();
    delete listeners.Release(listeners.default_result_printer());
    delete listeners.Release(listeners.default_xml_generator());
    listeners.Append(new RankFailurePrinter(rank));
  }

  const int local_failed = RUN_ALL_TESTS() != 0 ? 1 : 0;
  std::vector<int> failed(static_cast<size_t>(ranks), 0);
  MPI_Gather(&local_failed, 1, MPI_INT, failed.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
  int any_failed = local_failed;
  MPI_Allreduce(&local_failed, &any_failed, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  if (rank == 0 && any_failed) {
    std::string list;
    for (int r = 0; r < ranks; ++r) {
      if (failed[r]) list += (list.empty() ? "" : ", ") + std::to_string(r);
    }
    std::fprintf(stderr, "MPI test FAILED on rank(s) %s of %d\n", list.c_str(), ranks);
  }
  MPI_Finalize();
  return any_failed ? 1 : 0;
}
