// An owned Embree device with its error callback and memory monitor registered: every Embree
// failure becomes an absl::Status, and the bytes Embree holds are counted as it allocates them.
#pragma once

#include <embree3/rtcore.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace mortar::raycast {

struct DeviceOptions {
  // Passed to rtcNewDevice, e.g. "threads=2" or "verbose=1"; empty = Embree's defaults.
  std::string config;
  // When > 0, an Embree allocation that would take the device past this many bytes is refused
  // and the call that made it fails with RTC_ERROR_OUT_OF_MEMORY.
  int64_t memory_limit_bytes = 0;
};

// Name of an Embree error code, e.g. "RTC_ERROR_INVALID_ARGUMENT".
const char* RtcErrorName(RTCError code);

class EmbreeDevice {
 public:
  // Creates the device and registers the callbacks. Scenes hold a shared_ptr to their device,
  // because Embree calls back into this object until the last of them is released.
  static absl::StatusOr<std::shared_ptr<EmbreeDevice>> Create(const DeviceOptions& options = {});

  ~EmbreeDevice();
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;

  RTCDevice get() const { return device_; }

  // OK, or the pending error of this thread on the device (rtcGetDeviceError, which also clears
  // it) with the callback's last message; `context` says which call it followed.
  absl::Status CheckError(absl::string_view context) const;

  // Bytes Embree holds now (buffers it allocated, BVH nodes and leaves, build scratch), and the
  // most it has held, from the memory monitor callback.
  int64_t bytes_in_use() const { return bytes_in_use_.load(std::memory_order_relaxed); }
  int64_t peak_bytes() const { return peak_bytes_.load(std::memory_order_relaxed); }

  // The last error the callback reported (code RTC_ERROR_NONE when none yet).
  RTCError last_error_code() const;
  std::string last_error_message() const;

  // Held by ChunkScene::Create around its build, so that the monitor's delta is that scene's
  // alone; Embree still builds each scene with all its threads.
  std::mutex& build_mutex() const { return build_mutex_; }

 private:
  EmbreeDevice(RTCDevice device, int64_t memory_limit_bytes)
      : device_(device), memory_limit_bytes_(memory_limit_bytes) {}
  static void OnError(void* user, RTCError code, const char* message);
  static bool OnMemory(void* user, ssize_t bytes, bool post);

  RTCDevice device_;
  const int64_t memory_limit_bytes_;
  std::atomic<int64_t> bytes_in_use_{0};
  std::atomic<int64_t> peak_bytes_{0};
  mutable std::mutex error_mutex_;
  RTCError last_error_code_ = RTC_ERROR_NONE;
  std::string last_error_message_;
  mutable std::mutex build_mutex_;
};

}  // namespace mortar::raycast
