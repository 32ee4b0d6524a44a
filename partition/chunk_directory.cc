#include "partition/chunk_directory.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <random>

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "common/mpi_util.h"
#include "common/process_memory.h"
#include "common/status_macros.h"

namespace mortar::partition {
namespace fs = std::filesystem;
namespace {

absl::StatusOr<std::string> MakeTempDirBeside(const std::string& out_dir, bool force) {
  std::error_code ec;
  std::string trimmed = out_dir;
  while (trimmed.size() > 1 && trimmed.back() == '/') trimmed.pop_back();
  const fs::path out = fs::path(trimmed).lexically_normal();
  const std::string name = out.filename().string();
  if (name.empty() || name == "." || name == ".." || out == out.root_path()) {
    return absl::InvalidArgumentError(absl::StrCat(
        out_dir, ": not a usable output path (name a new directory, not '.', '..' or '/')"));
  }
  if (fs::exists(out, ec) && !force) {
    return absl::AlreadyExistsError(
        absl::StrCat(out_dir, ": output exists (pass --force to replace it)"));
  }
  if (fs::exists(out, ec) && !fs::is_directory(out, ec)) {
    return absl::AlreadyExistsError(absl::StrCat(out_dir, ": exists and is not a directory"));
  }
  const fs::path parent = out.has_parent_path() ? out.parent_path() : fs::path(".");
  std::random_device rd;
  const std::string temp =
      (parent / absl::StrCat(".", out.filename().string(), ".tmp-", getpid(), "-", rd() % 1000000))
          .string();
  if (::mkdir(temp.c_str(), 0755) != 0) {
    return absl::PermissionDeniedError(absl::StrCat(
        out_dir, ": cannot create output beside it in ", parent.string(), ": ",
        std::strerror(errno)));
  }
  return temp;
}

// On a host whose disk does not hold rank 0's temporary directory: the same checks of
// `out_dir`, naming the host, then the same `temp` path made here. False when it was there after
// all (shared storage that showed it late): rank 0 commits it.
absl::StatusOr<bool> MakeDirOnThisHost(const std::string& out_dir, const std::string& temp,
                                       bool force) {
  std::error_code ec;
  const std::string host = ProcessorName();
  if (fs::exists(out_dir, ec) && !force) {
    return absl::AlreadyExistsError(
        absl::StrCat(out_dir, ": output exists on host ", host, " (pass --force to replace it)"));
  }
  if (::mkdir(temp.c_str(), 0755) == 0) return true;
  if (errno == EEXIST) return false;
  return absl::PermissionDeniedError(absl::StrCat(
      out_dir, ": cannot create output beside it on host ", host, ": ", std::strerror(errno)));
}

}  // namespace

absl::StatusOr<ChunkDirectoryWriter> ChunkDirectoryWriter::Begin(MPI_Comm comm,
                                                                 const std::string& out_dir,
                                                                 bool force) {
  const int rank = CommRank(comm);
  absl::StatusOr<std::string> temp = std::string();
  if (rank == 0) temp = MakeTempDirBeside(out_dir, force);
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, temp.status()));
  std::string path = *temp;
  MORTAR_RETURN_IF_ERROR(BroadcastString(comm, path));
  // Each host's lowest rank looks for it, after rank 0 made it: where it is not there, the
  // host's own disk holds the output, and the host gets a directory of its own.
  MORTAR_ASSIGN_OR_RETURN(const NodePlace node, PlaceOnNode(comm));
  std::error_code ec;
  absl::StatusOr<bool> made = rank == 0;
  if (rank != 0 && node.rank == 0 && !fs::is_directory(path, ec)) {
    made = MakeDirOnThisHost(out_dir, path, force);
  }
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, made.status()));
  return ChunkDirectoryWriter(comm, out_dir, path, force, *made);
}

ChunkDirectoryWriter::ChunkDirectoryWriter(ChunkDirectoryWriter&& other) noexcept
    : comm_(other.comm_),
      out_dir_(std::move(other.out_dir_)),
      temp_dir_(std::move(other.temp_dir_)),
      force_(other.force_),
      maker_(other.maker_),
      committed_(other.committed_) {
  other.committed_ = true;  // the moved-from object owns nothing to clean up
}

ChunkDirectoryWriter::~ChunkDirectoryWriter() {
  if (committed_ || temp_dir_.empty() || !maker_) return;
  std::error_code ec;
  fs::remove_all(temp_dir_, ec);
}

absl::StatusOr<std::vector<std::string>> ChunkDirectoryWriter::WriteChunks(
    const std::vector<SceneChunk>& chunks) {
  absl::Status local;
  std::string digests;  // 64 hex digits a chunk
  for (const SceneChunk& c : chunks) {
    std::string sha256;
    local = WriteChunkFile(temp_dir_ + "/" + ChunkFileName(c.header, c.header_bits), c, &sha256);
    if (!local.ok()) break;
    digests += sha256;
  }
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm_, local));
  const int ranks = CommSize(comm_);
  int bytes = static_cast<int>(digests.size());
  std::vector<int> counts(ranks), displs(ranks, 0);
  MORTAR_RETURN_IF_ERROR(MpiStatus(
      MPI_Gather(&bytes, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, comm_), "MPI_Gather"));
  uint64_t total = 0;
  for (int r = 0; r < ranks; ++r) {
    displs[r] = static_cast<int>(total);
    total += static_cast<uint64_t>(counts[r]);
  }
  std::string all(CommRank(comm_) == 0 ? total : 0, '\0');
  MORTAR_RETURN_IF_ERROR(MpiStatus(MPI_Gatherv(digests.data(), bytes, MPI_CHAR, all.data(),
                                               counts.data(), displs.data(), MPI_CHAR, 0, comm_),
                                   "MPI_Gatherv (chunk SHA-256)"));
  std::vector<std::string> out;
  for (uint64_t at = 0; at + 64 <= all.size(); at += 64) out.push_back(all.substr(at, 64));
  return out;
}

absl::Status ChunkDirectoryWriter::Commit(const Manifest& manifest) {
  absl::Status local;
  // Rank 0's manifest (it alone holds every chunk's SHA-256), for every host's copy.
  std::string json = CommRank(comm_) == 0 ? ManifestJson(manifest) : std::string();
  MORTAR_RETURN_IF_ERROR(BroadcastString(comm_, json));
  if (maker_) {
    local = [&]() -> absl::Status {
      MORTAR_RETURN_IF_ERROR(
          WriteNewFile(temp_dir_ + "/manifest.json", {{json.data(), json.size()}}));
      std::error_code ec;
      std::string old;
      if (fs::exists(out_dir_, ec)) {
        if (!force_) {
          return absl::AlreadyExistsError(
              absl::StrCat(out_dir_, ": appeared while the partition ran; not replaced"));
        }
        old = temp_dir_ + ".old";
        if (::rename(out_dir_.c_str(), old.c_str()) != 0) {
          return absl::InternalError(absl::StrCat(out_dir_, ": cannot move the old output aside: ",
                                                  std::strerror(errno)));
        }
      }
      if (::rename(temp_dir_.c_str(), out_dir_.c_str()) != 0) {
        const int err = errno;
        if (!old.empty()) ::rename(old.c_str(), out_dir_.c_str());
        return absl::InternalError(
            absl::StrCat(out_dir_, ": cannot rename output into place: ", std::strerror(err)));
      }
      if (!old.empty()) fs::remove_all(old, ec);
      return absl::OkStatus();
    }();
  }
  absl::Status agreed = AgreeOnStatus(comm_, local);
  committed_ = agreed.ok();
  return agreed;
}

absl::StatusOr<ChunkDirectoryWriter::Written> ChunkDirectoryWriter::WriteResult(
    const PartitionResult& result, const PartitionOptions& options,
    std::chrono::steady_clock::time_point start) {
  const int rank = CommRank(comm_), ranks = CommSize(comm_);
  Written out;
  const auto t_write = std::chrono::steady_clock::now();
  MORTAR_ASSIGN_OR_RETURN(std::vector<std::string> digests, WriteChunks(result.chunks));
  uint64_t chunk_bytes = 0;
  for (const SceneChunk& c : result.chunks) chunk_bytes += c.FileBytes();
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_write).count();
  MORTAR_RETURN_IF_ERROR(AllreduceMax(comm_, &out.seconds, 1));

  Manifest& manifest = out.manifest;
  absl::StatusOr<MeshIdentity> identity = MeshIdentity{};
  if (rank == 0) identity = IdentifyMesh(options.mesh_path);
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm_, identity.status()));
  manifest.mesh = *identity;
  manifest.bbox = result.bbox;
  manifest.min_facets_per_chunk = options.min_facets_per_chunk;
  manifest.max_facets_per_chunk = result.max_facets_per_chunk;
  manifest.header_bits = result.header_bits;
  manifest.ranks = ranks;
  manifest.chunks = result.all_chunks;
  manifest.chunk_sha256 = std::move(digests);
  manifest.materials = result.material_names;
  manifest.material_bytes = result.material_names.empty() ? 0 : 2;
  if (rank != 0) manifest.chunk_sha256.assign(manifest.chunks.size(), "");  // rank 0 writes it
  manifest.times = result.times;
  manifest.times.write = out.seconds;
  manifest.times.total =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  MORTAR_RETURN_IF_ERROR(AllreduceMax(comm_, &manifest.times.total, 1));
  manifest.max_exchange_bytes = options.max_exchange_bytes;
  manifest.exchange_rounds = result.exchange_rounds;
  uint64_t rss = PeakRssBytes();
  manifest.peak_rss_bytes_per_rank.resize(ranks);
  MORTAR_RETURN_IF_ERROR(MpiStatus(MPI_Allgather(&rss, 1, MPI_UINT64_T,
                                                 manifest.peak_rss_bytes_per_rank.data(), 1,
                                                 MPI_UINT64_T, comm_),
                                   "MPI_Allgather (peak RSS)"));
  std::vector<uint64_t> bytes_written = {chunk_bytes};
  MORTAR_RETURN_IF_ERROR(AllreduceSum(comm_, bytes_written));
  out.bytes = bytes_written[0];
  MORTAR_RETURN_IF_ERROR(Commit(manifest));
  return out;
}

}  // namespace mortar::partition
