#include "client/multi_hit_file.h"

#include <charconv>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace mortar::client {

std::string MultiHitCsvHeader(uint32_t columns) {
  return "ray,k" + HitCsvFieldNames(columns) + ",more";
}

absl::StatusOr<std::unique_ptr<MultiHitCsvWriter>> MultiHitCsvWriter::Create(
    const std::string& path, uint32_t columns) {
  if (!absl::EndsWith(path, ".csv")) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": every hit of a ray is written as .csv (there is no binary form)"));
  }
  MORTAR_ASSIGN_OR_RETURN(std::unique_ptr<AtomicFile> file, AtomicFile::Create(path));
  const std::string header = MultiHitCsvHeader(columns) + "\n";
  MORTAR_RETURN_IF_ERROR(file->Write(header.data(), header.size()));
  return std::unique_ptr<MultiHitCsvWriter>(new MultiHitCsvWriter(std::move(file), columns));
}

absl::Status MultiHitCsvWriter::Append(const MultiHits& part) {
  buffer_.clear();
  char buf[24];
  for (size_t i = 0; i < part.count.size(); ++i, ++rays_) {
    const std::span<const Hit> hits = part.of(i);
    for (size_t k = 0; k < hits.size(); ++k) {
      buffer_.append(buf, std::to_chars(buf, buf + sizeof buf, rays_).ptr);
      buffer_.push_back(',');
      buffer_.append(buf, std::to_chars(buf, buf + sizeof buf, k).ptr);
      AppendHitCsvFields(buffer_, hits[k], columns_);
      buffer_.append(k + 1 == hits.size() && part.more[i] ? ",1\n" : ",0\n");
    }
    hits_ += hits.size();
  }
  return file_->Write(buffer_.data(), buffer_.size());
}

}  // namespace mortar::client
