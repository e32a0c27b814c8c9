/// @file memory.h
/// @brief Refusing work that would not fit in memory, before it starts: the
///        modelling steps, the bricks, the image and the shadow maps each
///        estimate their bytes and call check_memory first, so a too-fine
///        voxel size or resolution is a clear error, not an OOM kill.
#pragma once
#include <string>

namespace cumulo {

/// MemAvailable from /proc/meminfo (bytes), or 0 if unknown.
double available_memory_bytes();

/// @throw InputError naming @a what and both figures when @a bytes exceed
///        75% of the memory available now, ending with @a advice.
void check_memory(double bytes, const std::string& what, const std::string& advice = "use a larger voxel size");

} // namespace cumulo
