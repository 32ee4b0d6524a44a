// Client::TraceCamera: one CameraRequest out, a stream of HitBatch bands of whole rows back.
// CameraRequest has no way to ask for the rest of a frame, so a frame that ends UNAVAILABLE is
// traced again whole on another gateway, over the rows already written.
#include <grpcpp/client_context.h>

#include <algorithm>
#include <functional>
#include <span>

#include "absl/strings/str_cat.h"
#include "client/client.h"
#include "client/gateway_pool.h"
#include "client/grpc_status.h"
#include "client/rpc_messages.h"
#include "common/status_macros.h"

namespace mortar::client {
namespace {

v1::Vec3 ToVec3(const std::array<double, 3>& v) {
  v1::Vec3 out;
  out.set_x(v[0]);
  out.set_y(v[1]);
  out.set_z(v[2]);
  return out;
}

v1::CameraRequest::Projection ToProto(Projection p) {
  switch (p) {
    case Projection::kFisheye:
      return v1::CameraRequest::FISHEYE;
    case Projection::kOrthographic:
      return v1::CameraRequest::ORTHOGRAPHIC;
    case Projection::kPinhole:
      break;
  }
  return v1::CameraRequest::PINHOLE;
}

// The rays a band answers: the length of the first field that has one value a ray.
size_t BandRays(const v1::HitBatch& b) {
  if (b.facet_size()) return static_cast<size_t>(b.facet_size());
  if (b.t_size()) return static_cast<size_t>(b.t_size());
  if (b.material_size()) return static_cast<size_t>(b.material_size());
  if (b.normals_size()) return static_cast<size_t>(b.normals_size() / 3);
  return static_cast<size_t>(std::max(b.u_size(), b.v_size()));
}

// One attempt's bands into the frame, checked as they come.
struct FrameReader {
  uint64_t width, pixels;
  uint32_t fields;
  std::span<Hit> hits;
  v1::TraceStats& stats;
  std::function<void(uint64_t done)> progress;
  uint64_t done = 0, index = 0;

  absl::Status ReadAll(grpc::ClientReader<v1::HitBatch>& reader) {
    v1::HitBatch band;
    while (reader.Read(&band)) {
      const uint64_t n = BandRays(band);
      if (n == 0 || n % width != 0 || n > pixels - done) {
        return absl::InternalError(absl::StrCat("TraceCamera: message ", index, " holds ", n,
                                                " pixels: not whole rows of ", width,
                                                " within the ", pixels - done, " left"));
      }
      const MessageInfo m{index, done, n};
      MORTAR_RETURN_IF_ERROR(DecodeHitsInto(band, m, hits.subspan(done, n), fields));
      AddStats(band.stats(), stats);
      done += n;
      ++index;
      progress(done);
    }
    return absl::OkStatus();
  }
  absl::Status Complete() const {
    if (done == pixels) return absl::OkStatus();
    return absl::InternalError(absl::StrCat("TraceCamera: the server ended the frame after ", done,
                                            " of ", pixels, " pixels"));
  }
};

}  // namespace

absl::Status Client::TraceCamera(const CameraSpec& camera, std::span<Hit> hits,
                                 uint32_t rows_per_message) {
  last_stats_.Clear();
  last_f64_rays_ = 0;
  MORTAR_ASSIGN_OR_RETURN(Camera checked, Camera::Make(camera));
  const uint64_t pixels = checked.pixels(), width = camera.width;
  if (hits.size() != pixels) {
    return absl::InvalidArgumentError(absl::StrCat("TraceCamera: ", camera.width, "x",
                                                   camera.height, " pixels but ", hits.size(),
                                                   " hit slots"));
  }
  v1::CameraRequest request;
  request.set_projection(ToProto(camera.projection));
  *request.mutable_eye() = ToVec3(camera.eye);
  *request.mutable_look_at() = ToVec3(camera.look_at);
  *request.mutable_up() = ToVec3(camera.up);
  request.set_fov_degrees(camera.fov_degrees);
  request.set_ortho_width(camera.ortho_width);
  request.set_width(camera.width);
  request.set_height(camera.height);
  request.set_jitter(camera.jitter);
  request.set_jitter_seed(camera.jitter_seed);
  request.set_rows_per_message(rows_per_message);
  const uint32_t fields = options_.hit_fields;
  if (fields != kAllHitFields) SetHitFieldPaths(fields, *request.mutable_hit_fields());
  const GatewayPool::Deadline deadline = pool_->CallDeadline();
  Failover failover(*pool_, "TraceCamera");
  absl::Status status;
  uint64_t reported = 0;  // progress never goes back when a frame starts again
  while (std::optional<size_t> g = failover.Next()) {
    last_stats_.Clear();
    grpc::ClientContext context;
    pool_->Prepare(context, deadline);
    std::unique_ptr<grpc::ClientReader<v1::HitBatch>> reader =
        pool_->stub(*g).TraceCamera(&context, request);
    auto progress = [&](uint64_t done) {
      if (done <= reported) return;
      reported = done;
      if (options_.progress) options_.progress(done, pixels);
    };
    FrameReader frame{width, pixels, fields, hits, last_stats_, progress};
    absl::Status local = frame.ReadAll(*reader);
    if (!local.ok()) {
      context.TryCancel();
      reader->Finish().ok();  // the call's own status says only that it was cancelled
      return local;
    }
    status = ToAbslStatus(reader->Finish());
    if (failover.ShouldRetry(*g, status)) continue;
    MORTAR_RETURN_IF_ERROR(status);
    return frame.Complete();
  }
  return failover.Exhausted(status);
}

}  // namespace mortar::client
