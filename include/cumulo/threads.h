/// @file threads.h
/// @brief How many threads cumulo may use now: TBB's arena, limited by the
///        tbb::global_control that `cumulo --threads N` (set_threads) holds.
///        Libraries with their own pools (OpenEXR) are sized from it.
#pragma once
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cstddef>

namespace cumulo {

/// At least 1. this_task_arena::max_concurrency() alone ignores the
/// global_control limit (it stays the core count).
inline int allowed_threads()
{
    const std::size_t arena = std::size_t(std::max(1, tbb::this_task_arena::max_concurrency()));
    return int(std::max<std::size_t>(
        1, std::min(arena, tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism))));
}

} // namespace cumulo
