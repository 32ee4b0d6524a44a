// TurnOffMutexDeadlockDetection: two absl::Mutexes taken in both orders, each case in a child
// process, so that neither the abort nor the mode reaches the test process.
#include "common/mutex_checks.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>

#include "absl/synchronization/mutex.h"

namespace mortar {
namespace {

// Runs the two lock orders in a child (stderr closed) and returns its wait status.
int InvertedOrderInChild(bool turn_off) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int null = open("/dev/null", O_WRONLY);
    if (null >= 0) dup2(null, STDERR_FILENO);
    if (turn_off) TurnOffMutexDeadlockDetection();
    absl::Mutex a, b;
    a.Lock();
    b.Lock();
    b.Unlock();
    a.Unlock();
    b.Lock();
    a.Lock();  // the graph's cycle: a before b, then b before a
    a.Unlock();
    b.Unlock();
    _exit(0);
  }
  int status = 0;
  EXPECT_EQ(waitpid(pid, &status, 0), pid);
  return status;
}

TEST(MutexChecks, DefaultAbortsOnAnInvertedLockOrder) {
  const int status = InvertedOrderInChild(false);
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
    GTEST_SKIP() << "this Abseil was built with NDEBUG: its deadlock detection is off already";
  }
  ASSERT_TRUE(WIFSIGNALED(status)) << "status " << status;
  EXPECT_EQ(WTERMSIG(status), SIGABRT);
}

TEST(MutexChecks, TurnedOffTheInvertedOrderRuns) {
  const int status = InvertedOrderInChild(true);
  ASSERT_TRUE(WIFEXITED(status)) << "the child died of signal " << WTERMSIG(status);
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

}  // namespace
}  // namespace mortar
