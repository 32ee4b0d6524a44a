#include "raycast/embree_device.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "spdlog/spdlog.h"

namespace mortar::raycast {

const char* RtcErrorName(RTCError code) {
  switch (code) {
    case RTC_ERROR_NONE:
      return "RTC_ERROR_NONE";
    case RTC_ERROR_UNKNOWN:
      return "RTC_ERROR_UNKNOWN";
    case RTC_ERROR_INVALID_ARGUMENT:
      return "RTC_ERROR_INVALID_ARGUMENT";
    case RTC_ERROR_INVALID_OPERATION:
      return "RTC_ERROR_INVALID_OPERATION";
    case RTC_ERROR_OUT_OF_MEMORY:
      return "RTC_ERROR_OUT_OF_MEMORY";
    case RTC_ERROR_UNSUPPORTED_CPU:
      return "RTC_ERROR_UNSUPPORTED_CPU";
    case RTC_ERROR_CANCELLED:
      return "RTC_ERROR_CANCELLED";
  }
  return "RTC_ERROR_(unrecognised)";
}

namespace {

absl::Status ToStatus(RTCError code, absl::string_view message) {
  const std::string text = absl::StrCat("Embree: ", RtcErrorName(code), ": ", message);
  switch (code) {
    case RTC_ERROR_NONE:
      return absl::OkStatus();
    case RTC_ERROR_INVALID_ARGUMENT:
      return absl::InvalidArgumentError(text);
    case RTC_ERROR_INVALID_OPERATION:
      return absl::FailedPreconditionError(text);
    case RTC_ERROR_OUT_OF_MEMORY:
      return absl::ResourceExhaustedError(text);
    case RTC_ERROR_UNSUPPORTED_CPU:
      return absl::UnimplementedError(text);
    case RTC_ERROR_CANCELLED:
      return absl::CancelledError(text);
    default:
      return absl::InternalError(text);
  }
}

}  // namespace

absl::StatusOr<std::shared_ptr<EmbreeDevice>> EmbreeDevice::Create(const DeviceOptions& options) {
  RTCDevice device = rtcNewDevice(options.config.empty() ? nullptr : options.config.c_str());
  if (device == nullptr) {
    // Without a device the error is kept on the null device.
    return ToStatus(rtcGetDeviceError(nullptr),
                    absl::StrCat("rtcNewDevice(\"", options.config, "\") failed"));
  }
  std::shared_ptr<EmbreeDevice> self(new EmbreeDevice(device, options.memory_limit_bytes));
  rtcSetDeviceErrorFunction(device, &EmbreeDevice::OnError, self.get());
  rtcSetDeviceMemoryMonitorFunction(device, &EmbreeDevice::OnMemory, self.get());
  return self;
}

EmbreeDevice::~EmbreeDevice() {
  // Scenes hold shared_ptrs to this object, so none is left to call back after the release.
  rtcReleaseDevice(device_);
}

void EmbreeDevice::OnError(void* user, RTCError code, const char* message) {
  auto* self = static_cast<EmbreeDevice*>(user);
  spdlog::error("Embree error {}: {}", RtcErrorName(code), message ? message : "");
  std::lock_guard<std::mutex> lock(self->error_mutex_);
  self->last_error_code_ = code;
  self->last_error_message_ = message ? message : "";
}

bool EmbreeDevice::OnMemory(void* user, ssize_t bytes, bool /*post*/) {
  auto* self = static_cast<EmbreeDevice*>(user);
  // Embree calls with bytes > 0 before allocating and bytes < 0 after freeing.
  const int64_t now = self->bytes_in_use_.fetch_add(bytes, std::memory_order_relaxed) + bytes;
  if (bytes > 0 && self->memory_limit_bytes_ > 0 && now > self->memory_limit_bytes_) {
    // A refused allocation never happens, so it must not stay counted.
    self->bytes_in_use_.fetch_sub(bytes, std::memory_order_relaxed);
    return false;
  }
  int64_t peak = self->peak_bytes_.load(std::memory_order_relaxed);
  while (now > peak &&
         !self->peak_bytes_.compare_exchange_weak(peak, now, std::memory_order_relaxed)) {
  }
  return true;
}

absl::Status EmbreeDevice::CheckError(absl::string_view context) const {
  const RTCError code = rtcGetDeviceError(device_);
  if (code == RTC_ERROR_NONE) return absl::OkStatus();
  return ToStatus(code, absl::StrCat(context, ": ", last_error_message()));
}

RTCError EmbreeDevice::last_error_code() const {
  std::lock_guard<std::mutex> lock(error_mutex_);
  return last_error_code_;
}

std::string EmbreeDevice::last_error_message() const {
  std::lock_guard<std::mutex> lock(error_mutex_);
  return last_error_message_;
}

}  // namespace mortar::raycast
