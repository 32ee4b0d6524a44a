#include "partition/partitioner.h"

#include <chrono>
#include <cstring>
#include <limits>

#include "absl/strings/str_cat.h"
#include "common/mpi_util.h"
#include "common/status_macros.h"
#include "mesh/mesh_reader.h"
#include "partition/adaptive_cells.h"
#include "partition/chunk_builder.h"
#include "partition/exchange.h"
#include "partition/facet_record.h"
#include "partition/morton.h"
#include "partition/slice_load.h"
#include "spdlog/spdlog.h"

namespace mortar::partition {
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Logs a finished phase on rank 0: facets, bytes, seconds, rate.
void LogPhase(int rank, const char* phase, uint64_t facets, uint64_t bytes, double seconds) {
  if (rank != 0) return;
  spdlog::info("{:<8} {:>12} facets {:>10.1f} MiB {:>8.3f} s {:>8.2f} Mfacets/s", phase, facets,
               double(bytes) / (1 << 20), seconds, seconds > 0 ? facets / seconds / 1e6 : 0.0);
}

// Redraws "exchange: round k/R" on `out` every 16 rounds and clears it after the last.
void ExchangeProgress(FILE* out, uint64_t round, uint64_t rounds) {
  if (round == rounds) {
    std::fprintf(out, "\r%60s\r", "");
  } else if (round % 16 == 0) {
    std::fprintf(out, "\rexchange: round %llu/%llu", (unsigned long long)round,
                 (unsigned long long)rounds);
  }
  std::fflush(out);
}

// Reads this rank's facets and their vertices and checks its share of the vertex array.
absl::StatusOr<LoadedSlice> LoadPhase(const mesh::MeshFile& mesh, int rank, int ranks) {
  uint64_t checked = 0;
  MORTAR_RETURN_IF_ERROR(CheckVerticesFinite(
      mesh, VertexSliceForRank(mesh.header().vertex_count, rank, ranks), &checked));
  MORTAR_ASSIGN_OR_RETURN(LoadedSlice slice,
                          LoadSlice(mesh, SliceForRank(mesh.header().facet_count, rank, ranks)));
  slice.bytes_read += checked;
  return slice;
}

// The top 64 bits of the Morton code of every facet of the slice; the centroid sums the
// vertices in facet order.
BigVector<uint64_t> FacetCodes(const LoadedSlice& slice, const MortonFrame& frame) {
  const uint64_t n = slice.facets.size();
  const double* c = slice.corner_xy.data();
  BigVector<uint64_t> codes(n);
  for (uint64_t f = 0; f < n; ++f, c += 6) {
    codes[f] = frame.CentroidCode64((c[0] + c[2] + c[4]) / 3.0, (c[1] + c[3] + c[5]) / 3.0);
  }
  return codes;
}

// Global box of the referenced vertices (FORMATS.md §2).
absl::Status GlobalBox(MPI_Comm comm, const LoadedSlice& slice, std::array<double, 6>& box) {
  double lo[3] = {slice.box[0], slice.box[1], slice.box[2]};
  double hi[3] = {slice.box[3], slice.box[4], slice.box[5]};
  MORTAR_RETURN_IF_ERROR(AllreduceMin(comm, lo, 3));
  MORTAR_RETURN_IF_ERROR(AllreduceMax(comm, hi, 3));
  if (lo[0] > hi[0]) {  // no facets anywhere
    box = {};
    return absl::OkStatus();
  }
  box = {lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]};
  return absl::OkStatus();
}

// This rank's facets as records: those it keeps in `own`, the others in `send` grouped by
// destination rank, each in global id order (a stable counting sort). Kept records never enter the
// send buffer, so that buffer can go back to the pool for the chunks as soon as the exchange ends.
// The vertex ids are read again from the file, in order, which is cheaper than gathering them
// back through the remap table.
template <class Record>
struct PackedRecords {
  BigVector<Record> own, send;
  std::vector<uint64_t> send_counts;  // per destination rank; this rank's are `own`
};

template <class Record>
absl::StatusOr<PackedRecords<Record>> PackRecords(const mesh::MeshFile& mesh, FacetSlice slice,
                                                  const BigVector<uint64_t>& headers,
                                                  const HeaderRanges& ranges, int rank,
                                                  int ranks) {
  using Id = decltype(Record::global_id);
  const uint64_t n = slice.size();
  PackedRecords<Record> out;
  std::vector<uint64_t> counts(ranks, 0);
  for (uint64_t f = 0; f < n; ++f) ++counts[ranges.OwnerOf(headers[f])];
  std::vector<uint64_t> at(ranks, 0);
  for (int r = 1; r < ranks; ++r) at[r] = at[r - 1] + (r - 1 == rank ? 0 : counts[r - 1]);
  out.own.resize(counts[rank]);
  out.send.resize(n - counts[rank]);
  uint64_t own_at = 0;
  constexpr uint64_t kBlock = 1 << 16;
  std::vector<uint64_t> ids(3 * std::min(n, kBlock));
  std::vector<uint16_t> materials(kRecordHasMaterial<Record> ? std::min(n, kBlock) : 0);
  for (uint64_t b = 0; b < n; b += kBlock) {
    const uint64_t m = std::min(kBlock, n - b);
    MORTAR_RETURN_IF_ERROR(mesh.ReadFacets(slice.begin + b, m, ids.data()));
    if constexpr (kRecordHasMaterial<Record>) {
      // Each id checked against the names here, where it enters, naming the facet and offset.
      MORTAR_RETURN_IF_ERROR(mesh.ReadMaterials(slice.begin + b, m, materials.data()));
    }
    for (uint64_t i = 0; i < m; ++i) {
      const uint64_t f = b + i;
      const int owner = ranges.OwnerOf(headers[f]);
      Record& r = owner == rank ? out.own[own_at++] : out.send[at[owner]++];
      r.header = headers[f];
      r.global_id = static_cast<Id>(slice.begin + f);  // fits: CompactRecordsFit
      for (int k = 0; k < 3; ++k) r.vertex[k] = static_cast<Id>(ids[3 * i + k]);
      if constexpr (kRecordHasMaterial<Record>) {
        r.material = materials[i];
        r.pad[0] = r.pad[1] = r.pad[2] = 0;
      }
    }
  }
  out.send_counts = std::move(counts);
  return out;
}

// Every rank's chunk summaries, in header order, on every rank.
absl::StatusOr<std::vector<ChunkInfo>> GatherChunkInfo(MPI_Comm comm,
                                                       const std::vector<SceneChunk>& chunks) {
  const int ranks = CommSize(comm), rank = CommRank(comm);
  std::vector<ChunkInfo> mine;
  for (const SceneChunk& c : chunks) {
    mine.push_back({c.header, rank, c.header_bits, c.facet_count(), c.vertex_count(), c.aabb});
  }
  static_assert(sizeof(ChunkInfo) == 80);
  int bytes = static_cast<int>(mine.size() * sizeof(ChunkInfo));
  std::vector<int> counts(ranks), displs(ranks, 0);
  MORTAR_RETURN_IF_ERROR(MpiStatus(
      MPI_Allgather(&bytes, 1, MPI_INT, counts.data(), 1, MPI_INT, comm), "MPI_Allgather"));
  uint64_t total = 0;
  for (int r = 0; r < ranks; ++r) {
    displs[r] = static_cast<int>(total);
    total += static_cast<uint64_t>(counts[r]);
  }
  // 2^24 chunks of 80 bytes stay far below INT_MAX bytes.
  std::vector<ChunkInfo> all(total / sizeof(ChunkInfo));
  MORTAR_RETURN_IF_ERROR(MpiStatus(MPI_Allgatherv(mine.data(), bytes, MPI_BYTE, all.data(),
                                                  counts.data(), displs.data(), MPI_BYTE, comm),
                                   "MPI_Allgatherv (chunk summaries)"));
  return all;  // ranks own increasing runs of cells, so rank order is curve order
}

}  // namespace

// Steps 4 and 5 with records of one width (CompactFacetRecord or FacetRecord); `t` is when the
// exchange phase began.
template <class Record>
absl::Status ExchangeAndBuild(MPI_Comm comm, const PartitionOptions& options, const mesh::MeshFile& mesh,
                              FacetSlice facets, BigVector<uint64_t>& headers,
                              const std::vector<Cell>& cells, Clock::time_point t,
                              PartitionResult& result) {
  const int rank = CommRank(comm), ranks = CommSize(comm);
  FILE* progress = rank == 0 ? options.progress : nullptr;
  auto max_of = [&](double seconds) -> absl::StatusOr<double> {
    MORTAR_RETURN_IF_ERROR(AllreduceMax(comm, &seconds, 1));
    return seconds;
  };
  absl::StatusOr<PackedRecords<Record>> packed =
      PackRecords<Record>(mesh, facets, headers, result.ranges, rank, ranks);
  headers = {};
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, packed.status()));
  absl::StatusOr<ExchangeResult> received = ExchangeRecords(
      comm, reinterpret_cast<const uint8_t*>(packed->send.data()), packed->send_counts,
      sizeof(Record), options.max_exchange_bytes,
      [progress](uint64_t round, uint64_t rounds) {
        if (progress) ExchangeProgress(progress, round, rounds);
      },
      reinterpret_cast<const uint8_t*>(packed->own.data()));
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, received.status()));
  packed->send = {};  // its memory serves the chunks
  BigVector<Record> own = std::move(packed->own);  // moving keeps its data where `from` points
  result.exchange_rounds = received->stats.rounds;
  uint64_t moved = received->stats.bytes_sent;
  {
    std::vector<uint64_t> total_moved = {moved};
    MORTAR_RETURN_IF_ERROR(AllreduceSum(comm, total_moved));
    moved = total_moved[0];
  }
  MORTAR_ASSIGN_OR_RETURN(result.times.exchange, max_of(Since(t)));
  LogPhase(rank, "exchange", mesh.header().facet_count, moved, result.times.exchange);
  if (rank == 0) spdlog::info("exchange: {} rounds", result.exchange_rounds);

  // 5. Chunks: group by cell, remap to local vertices.
  t = Clock::now();
  const uint64_t first = result.ranges.first[rank], end = result.ranges.first[rank + 1];
  std::vector<const Record*> from;
  for (const uint8_t* p : received->from) from.push_back(reinterpret_cast<const Record*>(p));
  absl::StatusOr<std::vector<SceneChunk>> chunks =
      BuildChunks(mesh, from, received->recv_counts, cells, first, end, &result.bytes_read,
                  progress);
  received = ExchangeResult{};
  own = {};
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, chunks.status()));
  result.chunks = std::move(*chunks);
  MORTAR_ASSIGN_OR_RETURN(result.all_chunks, GatherChunkInfo(comm, result.chunks));
  MORTAR_ASSIGN_OR_RETURN(result.times.remap, max_of(Since(t)));
  LogPhase(rank, "remap", mesh.header().facet_count, 0, result.times.remap);
  return absl::OkStatus();
}

uint64_t MaxFacetsPerChunk(const PartitionOptions& options) {
  return options.max_facets_per_chunk.value_or(4 * options.min_facets_per_chunk);
}

absl::StatusOr<PartitionResult> PartitionMesh(MPI_Comm comm, const PartitionOptions& options) {
  const int rank = CommRank(comm), ranks = CommSize(comm);
  const auto t_start = Clock::now();
  PartitionResult result;
  if (options.min_facets_per_chunk == 0) {
    return absl::InvalidArgumentError("--min-facets-per-chunk must be at least 1");
  }
  if (const uint64_t m = MaxFacetsPerChunk(options); m != 0 && m < options.min_facets_per_chunk) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--max-facets-per-chunk ", m, " is below --min-facets-per-chunk ",
        options.min_facets_per_chunk, " (0 turns splitting off)"));
  }
  auto max_of = [&](double t) -> absl::StatusOr<double> {
    MORTAR_RETURN_IF_ERROR(AllreduceMax(comm, &t, 1));
    return t;
  };

  // 1. Load.
  auto t = Clock::now();
  absl::StatusOr<mesh::MeshFile> mesh = mesh::MeshFile::Open(options.mesh_path);
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, mesh.status()));
  const mesh::MeshHeader header = mesh->header();
  result.facet_count = header.facet_count;
  result.vertex_count = header.vertex_count;
  // Same answer on every rank, so every rank returns here together.
  result.header_bits = HeaderBits(header.facet_count, options.min_facets_per_chunk);
  if (result.header_bits > kMaxHeaderBits) {
    return absl::InvalidArgumentError(absl::StrCat(
        header.facet_count, " facets with --min-facets-per-chunk ", options.min_facets_per_chunk,
        " need ", result.header_bits, "-bit headers; at most ", kMaxHeaderBits,
        " are supported (use --min-facets-per-chunk >= ",
        (header.facet_count >> kMaxHeaderBits) + 1, ")"));
  }
  absl::StatusOr<LoadedSlice> slice = LoadPhase(*mesh, rank, ranks);
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, slice.status()));
  result.bytes_read = slice->bytes_read;
  MORTAR_ASSIGN_OR_RETURN(result.times.load, max_of(Since(t)));
  LogPhase(rank, "load", header.facet_count, header.FileBytes(), result.times.load);

  // 2. Morton codes of the facet centroids in the global box.
  t = Clock::now();
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, GlobalBox(comm, *slice, result.bbox)));
  const MortonFrame frame = MortonFrame::FromBox(result.bbox.data());
  BigVector<uint64_t> headers = FacetCodes(*slice, frame);
  MORTAR_ASSIGN_OR_RETURN(result.times.morton, max_of(Since(t)));
  LogPhase(rank, "morton", header.facet_count, 0, result.times.morton);

  // 3. Assign: the cells (base n bits, split above M by collective histograms), then an
  // equal-weight cut of the curve of cells.
  t = Clock::now();
  result.max_facets_per_chunk = MaxFacetsPerChunk(options);
  absl::StatusOr<AdaptiveCells> cells =
      MakeAdaptiveCells(comm, headers, result.header_bits, result.max_facets_per_chunk);
  MORTAR_RETURN_IF_ERROR(AgreeOnStatus(comm, cells.status()));
  result.split_cells = cells->split_cells;
  result.split_rounds = cells->rounds;
  for (uint64_t& h : headers) h = cells->CellOf(h);  // from now on, each facet's cell index
  std::vector<uint64_t> histogram(cells->cells.size());
  for (size_t i = 0; i < histogram.size(); ++i) histogram[i] = cells->cells[i].count;
  result.ranges = CutByWeight(histogram, ranks);
  MORTAR_ASSIGN_OR_RETURN(result.times.assign, max_of(Since(t)));
  LogPhase(rank, "assign", header.facet_count, histogram.size() * 8, result.times.assign);
  if (rank == 0) {
    spdlog::info("cells    {} chunks: {} base cells of {} bits, {} cells split above {} facets "
                 "in {} rounds", cells->cells.size(), uint64_t{1} << result.header_bits,
                 result.header_bits, result.split_cells, result.max_facets_per_chunk,
                 result.split_rounds);
  }

  // 4. Exchange.
  t = Clock::now();
  const FacetSlice facets = slice->facets;
  slice = LoadedSlice{};
  const bool compact =
      CompactRecordsFit(header.facet_count, header.vertex_count) && !options.wide_records;
  if (mesh->has_materials()) result.material_names = mesh->material_names();
  if (mesh->has_materials()) {
    MORTAR_RETURN_IF_ERROR(
        compact ? ExchangeAndBuild<CompactMaterialFacetRecord>(comm, options, *mesh, facets,
                                                               headers, cells->cells, t, result)
                : ExchangeAndBuild<MaterialFacetRecord>(comm, options, *mesh, facets, headers,
                                                        cells->cells, t, result));
  } else {
    MORTAR_RETURN_IF_ERROR(
        compact ? ExchangeAndBuild<CompactFacetRecord>(comm, options, *mesh, facets, headers,
                                                       cells->cells, t, result)
                : ExchangeAndBuild<FacetRecord>(comm, options, *mesh, facets, headers,
                                                cells->cells, t, result));
  }
  MORTAR_ASSIGN_OR_RETURN(result.times.total, max_of(Since(t_start)));
  return result;
}

}  // namespace mortar::partition
