// TraceCamera (FORMATS.md §5, common/camera.h): the gateway generates a camera frame band by band,
// each band of whole rows a job of the engine like a decoded RayBatch, and writes the bands'
// answers in row order. Up to kStreamAhead bands are in flight while the front one is written. The
// rays are made here, on the gateway, from the camera's few numbers: the client sends 100 bytes,
// not 48-72 a pixel; the ranks receive their rays as for any batch.
#pragma once

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/camera.h"
#include "mortar/v1/mortar.pb.h"
#include "server/engine/job.h"
#include "server/service/ray_stream.h"

namespace mortar::server {

// The camera of a request: INVALID_ARGUMENT naming the field (eye or look_at not set, and what
// Camera::Make refuses). An unset up is +z.
absl::StatusOr<Camera> DecodeCamera(const v1::CameraRequest& request);

// Rows per band: the request's rows_per_message, or as many rows as min(max_batch_rays, 65536)
// pixels hold; INVALID_ARGUMENT when a band would hold more than `max_batch_rays` pixels.
absl::StatusOr<uint32_t> CameraBandRows(const v1::CameraRequest& request, uint64_t max_batch_rays);

class CameraStream final
    : public JobStreamReactor<CameraStream, grpc::ServerWriteReactor<v1::HitBatch>> {
 public:
  CameraStream(StreamHost& host, grpc::CallbackServerContext& context,
               const v1::CameraRequest& request);
  ~CameraStream() override = default;

  // JobStreamReactor's, under mu_: writes the front band once its job is done, or ends the call.
  void Advance();
  void AbandonJobs();

 private:
  struct Band {
    // Null while the band waits for room in --max-inflight-rays, and when no pixel of the band
    // has a ray (rays == 0: all misses).
    std::shared_ptr<Job> job;
    uint64_t pixels = 0, rays = 0;
    // Fisheye: job ray i is pixel (*pixel_of)[i] of the band (shared with the job's RayMaker);
    // null for the other projections, whose every pixel has its ray (job ray i is pixel i).
    std::shared_ptr<const std::vector<uint32_t>> pixel_of;
  };

  // The rays of the band of `rows` rows from `row0` (and its pixels and rays).
  Job::RayMaker BandRays(uint32_t row0, uint32_t rows, Band& band) const;
  // Under mu_: submits bands until kStreamAhead are in flight, one waits for room, or the frame
  // is all submitted.
  void Fill();
  // Under mu_: the last band's job, or the refusal that ends the call.
  void Place(JobOutcome job);
  void Encode(const Band& band, v1::HitBatch& out) const;

  // Shared with the jobs whose rays it makes, which may outlive the call (abandoned jobs).
  std::shared_ptr<const Camera> camera_;
  uint32_t fields_ = 0;
  bool materials_ = false;
  uint32_t band_rows_ = 0;
  uint32_t next_row_ = 0;
  bool waiting_ = false;  // the last band waits for room (Fill submits no more meanwhile)
  v1::HitBatch answer_;
  std::deque<Band> queue_;
};

}  // namespace mortar::server
