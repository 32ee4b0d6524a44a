// IntersectAll's answers as a CSV file (mortar-query intersect-all): one line per hit,
// `ray,k,<fields>,more`, k counting a ray's hits from 0 nearest first and the fields those of a
// hits CSV (ray_files.h: t,facet,u,v,nx,ny,nz by default, or what --fields and --materials
// choose); `more` is 1 on a ray's last line when the ray crosses more surfaces past it, else 0.
// A ray without hits has no line. Written under a temporary name and renamed on Commit.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "client/client.h"
#include "client/ray_files.h"

namespace mortar::client {

std::string MultiHitCsvHeader(uint32_t columns);

class MultiHitCsvWriter {
 public:
  // A .csv path only: there is no binary multi-hit file (INVALID_ARGUMENT naming the extension).
  static absl::StatusOr<std::unique_ptr<MultiHitCsvWriter>> Create(const std::string& path,
                                                                   uint32_t columns);
  // The answers of the next rays (they follow those appended before), in order.
  absl::Status Append(const MultiHits& part);
  absl::Status Commit() { return file_->Commit(); }
  uint64_t rays() const { return rays_; }
  uint64_t hits() const { return hits_; }

 private:
  MultiHitCsvWriter(std::unique_ptr<AtomicFile> file, uint32_t columns)
      : file_(std::move(file)), columns_(columns) {}
  std::unique_ptr<AtomicFile> file_;
  uint32_t columns_;
  uint64_t rays_ = 0, hits_ = 0;
  std::string buffer_;
};

}  // namespace mortar::client
