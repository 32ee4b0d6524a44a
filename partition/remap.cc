#include "partition/remap.h"

#include <algorithm>
#include <array>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace mortar::partition {

int BitWidth(uint64_t v) { return v == 0 ? 0 : 64 - __builtin_clzll(v); }

void RadixSortBits(BigVector<uint64_t>& keys, int lo_bit, int hi_bit, BigVector<uint64_t>& scratch) {
  const int bits = hi_bit - lo_bit;
  if (bits <= 0 || keys.size() < 2) return;
  // Digits of at most 12 bits keep the 4096 counters and write cursors in L1/L2.
  const int passes = (bits + 11) / 12;
  const int digit = (bits + passes - 1) / passes;
  scratch.resize(keys.size());
  std::vector<uint64_t> count(size_t{1} << digit);
  for (int pass = 0; pass < passes; ++pass) {
    const int shift = lo_bit + pass * digit;
    const uint64_t mask = (uint64_t{1} << std::min(digit, hi_bit - shift)) - 1;  // not past hi_bit
    std::fill(count.begin(), count.end(), 0);
    for (uint64_t k : keys) ++count[(k >> shift) & mask];
    uint64_t sum = 0;
    for (uint64_t& c : count) sum += std::exchange(c, sum);
    for (uint64_t k : keys) scratch[count[(k >> shift) & mask]++] = k;
    keys.swap(scratch);
  }
}

namespace {

absl::Status TooManyVertices() {
  return absl::ResourceExhaustedError(
      "more than 2^32 distinct vertices referenced by one rank or chunk; use more ranks or a "
      "smaller --min-facets-per-chunk");
}

}  // namespace

bool PackedRefsFit(uint64_t count, uint64_t id_limit) {
  return BitWidth(id_limit == 0 ? 0 : id_limit - 1) + BitWidth(count == 0 ? 0 : count - 1) <= 64;
}

absl::Status RemapPackedRefsInto(BigVector<uint64_t>& packed, uint64_t id_limit,
                                 BigVector<uint64_t>& scratch, BigVector<uint64_t>& unique_ids,
                                 BigVector<uint32_t>& local) {
  const uint64_t count = packed.size();
  const int id_bits = BitWidth(id_limit == 0 ? 0 : id_limit - 1);
  const int slot_bits = BitWidth(count == 0 ? 0 : count - 1);
  local.resize(count);
  RadixSortBits(packed, slot_bits, slot_bits + id_bits, scratch);
  const uint64_t slot_mask = (uint64_t{1} << slot_bits) - 1;
  // Count first so unique_ids is sized once.
  uint64_t unique = 0, prev = ~uint64_t{0};
  for (uint64_t p : packed) {
    unique += (p >> slot_bits) != prev;
    prev = p >> slot_bits;
  }
  if (unique > (uint64_t{1} << 32)) return TooManyVertices();
  unique_ids.resize(unique);
  int64_t u = -1;
  prev = ~uint64_t{0};
  for (uint64_t p : packed) {
    const uint64_t id = p >> slot_bits;
    if (id != prev) {
      unique_ids[++u] = id;
      prev = id;
    }
    local[p & slot_mask] = static_cast<uint32_t>(u);
  }
  return absl::OkStatus();
}

absl::StatusOr<Remap> RemapPackedRefs(BigVector<uint64_t>& packed, uint64_t id_limit) {
  Remap out;
  BigVector<uint64_t> scratch;
  MORTAR_RETURN_IF_ERROR(RemapPackedRefsInto(packed, id_limit, scratch, out.unique_ids, out.local));
  return out;
}

absl::StatusOr<Remap> DedupAndRemap(const uint64_t* refs, uint64_t count, uint64_t id_limit) {
  if (PackedRefsFit(count, id_limit)) {
    const int slot_bits = BitWidth(count == 0 ? 0 : count - 1);
    BigVector<uint64_t> packed(count);
    for (uint64_t i = 0; i < count; ++i) packed[i] = (refs[i] << slot_bits) | i;
    return RemapPackedRefs(packed, id_limit);
  }
  Remap out;
  out.local.resize(count);
  auto emit = [&](uint64_t id, uint64_t slot) -> bool {
    if (out.unique_ids.empty() || out.unique_ids.back() != id) {
      if (out.unique_ids.size() == (uint64_t{1} << 32)) return false;
      out.unique_ids.push_back(id);
    }
    out.local[slot] = static_cast<uint32_t>(out.unique_ids.size() - 1);
    return true;
  };
  // Ids and slots too wide to pack into 64 bits: a comparison sort of pairs.
  std::vector<std::pair<uint64_t, uint64_t>> pairs(count);
  for (uint64_t i = 0; i < count; ++i) pairs[i] = {refs[i], i};
  std::sort(pairs.begin(), pairs.end());
  bool ok = true;
  for (const auto& [id, slot] : pairs) ok = ok && emit(id, slot);
  if (!ok) return TooManyVertices();
  return out;
}

}  // namespace mortar::partition
