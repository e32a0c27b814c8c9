/// @file memory.h
/// @brief Refusing work that would not fit in memory, before it starts: the
///        modelling steps, the bricks, the image and the shadow maps each
///        estimate their bytes and call check_memory first, so a too-fine
///        voxel size or resolution is a clear error, not an OOM kill.
#pragma once
#include <string>

namespace cumulo {

/// The memory this process may still use (bytes), or 0 if unknown: the
/// least of MemAvailable (/proc/meminfo), what its cgroup's memory limit
/// leaves (v2 memory.max or v1 memory.limit_in_bytes, less the usage; a
/// farm job or container is killed there, whatever the machine has free)
/// and the environment variable CUMULO_MEMORY_LIMIT (a size such as 8G:
/// a job's memory reservation, or the fuzz targets' small machine).
/// @param limited_by if given, set to the name of the figure that won
/// @throw InputError if CUMULO_MEMORY_LIMIT is not a size
double available_memory_bytes(const char** limited_by = nullptr);

/// The memory this process's cgroup may still use (bytes), or a negative
/// value when no limit applies: the least, over its group (named in
/// @a proc_self_cgroup, /proc/self/cgroup) and the group's ancestors under
/// @a sys_fs_cgroup (/sys/fs/cgroup), of the limit less the usage plus the
/// inactive file cache, which the kernel reclaims before it kills (as
/// kubelet's working set counts). cgroup v2 (memory.max, memory.current)
/// first, then v1 (memory/memory.limit_in_bytes, usage_in_bytes). In a
/// container the group is the root of what it sees ("/").
double cgroup_memory_left(const std::string& sys_fs_cgroup, const std::string& proc_self_cgroup);

/// A memory size as CUMULO_MEMORY_LIMIT gives it: bytes, or a number with
/// K, M, G or T (binary multiples; "KiB", "GB" … accepted), e.g. "8G".
/// @throw InputError naming the variable for anything else
double parse_memory_size(const std::string& text);

/// @throw InputError naming @a what and both figures when @a bytes exceed
///        75% of available_memory_bytes(), ending with @a advice.
void check_memory(double bytes, const std::string& what, const std::string& advice = "use a larger voxel size");

} // namespace cumulo
