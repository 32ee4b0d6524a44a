// What the partition unit tests share: their exact references compute in 128-bit integers, where
// 84-bit Morton codes, m·2^n and P·load cannot overflow.
#pragma once

namespace mortar::partition {

using u128 = unsigned __int128;

}  // namespace mortar::partition
