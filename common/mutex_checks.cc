#include "common/mutex_checks.h"

#include "absl/synchronization/mutex.h"

namespace mortar {

void TurnOffMutexDeadlockDetection() {
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
}

}  // namespace mortar
