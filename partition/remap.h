// Deduplicating vertex references and remapping them to local indices (report §2.4.1, §3.1).
//
// The report sorts the unique ids and binary-searches each reference. We get both results from one
// stable LSD radix sort of (id, slot) packed into a u64: O(n) and streaming, where n binary
// searches over a multi-megabyte table would each miss the cache.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "common/big_vector.h"

namespace mortar::partition {

struct Remap {
  BigVector<uint64_t> unique_ids;  // sorted ascending, no duplicates
  BigVector<uint32_t> local;       // local[i]: index of refs[i] in unique_ids
};

// Sorts `keys` ascending by bits [lo_bit, hi_bit) only, stably; `scratch` is resized and reused.
void RadixSortBits(BigVector<uint64_t>& keys, int lo_bit, int hi_bit, BigVector<uint64_t>& scratch);

// Number of bits needed to represent v (0 for v == 0).
int BitWidth(uint64_t v);

// Remaps `count` references (each < id_limit) to indices into their sorted unique ids. Fails only if
// more than 2^32 distinct ids are referenced (local indices are u32, as in chunk files).
absl::StatusOr<Remap> DedupAndRemap(const uint64_t* refs, uint64_t count, uint64_t id_limit);

// The same, for callers that build the packed keys themselves (saving a copy of the references):
// packed[i] = (ref_i << BitWidth(count - 1)) | i, possible when PackedRefsFit(count, id_limit).
// Sorts `packed` in place.
bool PackedRefsFit(uint64_t count, uint64_t id_limit);
absl::StatusOr<Remap> RemapPackedRefs(BigVector<uint64_t>& packed, uint64_t id_limit);

// As RemapPackedRefs, into the caller's arrays: `scratch` (the sort's) and `unique_ids` keep their
// capacity between calls, so a caller remapping many groups (chunks) touches their memory once;
// `local` is resized to packed.size().
absl::Status RemapPackedRefsInto(BigVector<uint64_t>& packed, uint64_t id_limit,
                                 BigVector<uint64_t>& scratch, BigVector<uint64_t>& unique_ids,
                                 BigVector<uint32_t>& local);

}  // namespace mortar::partition
