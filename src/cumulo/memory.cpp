/// @file memory.cpp
#include "cumulo/memory.h"
#include "cumulo/error.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace cumulo {

namespace {

/// What available_memory_bytes names when no cgroup or variable is tighter
/// (check_memory's message then adds no source).
constexpr const char* kMachineMemory = "the machine's available memory";

/// The first number in the file @a path, or a negative value when the file
/// is missing or holds none ("max": cgroup v2's "no limit").
double number_in(const std::string& path)
{
    std::ifstream in(path);
    double v = -1.0;
    if (!(in >> v)) return -1.0;
    return v;
}

/// The value of @a key in a cgroup memory.stat file, or 0.
double stat_value(const std::string& path, const std::string& key)
{
    std::ifstream in(path);
    std::string k;
    double v = 0.0;
    while (in >> k >> v)
        if (k == key) return v;
    return 0.0;
}

/// This process's cgroup in the hierarchy whose /proc/self/cgroup line has
/// @a controller ("" for cgroup v2's "0::" line), or "" if none.
std::string cgroup_path(const std::string& proc_self_cgroup, const std::string& controller)
{
    std::ifstream in(proc_self_cgroup);
    std::string line;
    while (std::getline(in, line)) {
        const size_t a = line.find(':'), b = a == std::string::npos ? a : line.find(':', a + 1);
        if (b == std::string::npos) continue;
        const std::string controllers = line.substr(a + 1, b - a - 1);
        const bool match = controller.empty()
            ? line.compare(0, a, "0") == 0 && controllers.empty()
            : ("," + controllers + ",").find("," + controller + ",") != std::string::npos;
        if (match) return line.substr(b + 1);
    }
    return "";
}

/// The least that a cgroup and its ancestors (below @a root, from the
/// group of @a path up) still allow: limit less usage plus inactive file
/// cache, which the kernel reclaims before it kills (as kubelet's working
/// set counts). Negative when none of them has a limit.
double least_left(const std::string& root, std::string path, const char* limit_file, const char* usage_file,
                  const char* inactive_key)
{
    double least = -1.0;
    for (;;) {
        const std::string dir = root + path + (path.empty() || path.back() == '/' ? "" : "/");
        const double limit = number_in(dir + limit_file);
        // v2 writes "max" for no limit; v1 a number near 2^63.
        if (limit > 0.0 && limit < 1e18) {
            const double used = number_in(dir + usage_file);
            if (used >= 0.0) {
                const double left = std::max(0.0, limit - used + stat_value(dir + "memory.stat", inactive_key));
                if (least < 0.0 || left < least) least = left;
            }
        }
        if (path.empty() || path == "/") break;
        const size_t slash = path.find_last_of('/');
        path = slash == std::string::npos ? "" : path.substr(0, slash);
    }
    return least;
}

} // namespace

double cgroup_memory_left(const std::string& sys_fs_cgroup, const std::string& proc_self_cgroup)
{
    const double v2 =
        least_left(sys_fs_cgroup, cgroup_path(proc_self_cgroup, ""), "memory.max", "memory.current", "inactive_file");
    if (v2 >= 0.0) return v2;
    return least_left(sys_fs_cgroup + "/memory", cgroup_path(proc_self_cgroup, "memory"), "memory.limit_in_bytes",
                      "memory.usage_in_bytes", "total_inactive_file");
}

double parse_memory_size(const std::string& text)
{
    // "<number>[K|M|G|T][i][B]", binary multiples (as top and free -h show them).
    const char* s = text.c_str();
    char* end = nullptr;
    const double v = std::strtod(s, &end);
    std::string unit(end);
    while (!unit.empty() && std::isspace(static_cast<unsigned char>(unit.front()))) unit.erase(0, 1);
    for (char& c : unit) c = char(std::toupper(static_cast<unsigned char>(c)));
    if (unit.size() > 1 && unit.back() == 'B') unit.pop_back();
    if (unit.size() == 2 && unit[1] == 'I') unit.pop_back();
    double scale = 0.0;
    if (unit.empty() || unit == "B") scale = 1.0;
    else if (unit == "K") scale = 1024.0;
    else if (unit == "M") scale = 1024.0 * 1024.0;
    else if (unit == "G") scale = 1024.0 * 1024.0 * 1024.0;
    else if (unit == "T") scale = 1024.0 * 1024.0 * 1024.0 * 1024.0;
    if (end == s || scale == 0.0 || !std::isfinite(v) || v <= 0.0)
        throw InputError("CUMULO_MEMORY_LIMIT: '" + text +
                         "' is not a memory size (bytes, or a number with K, M, G "
                         "or T, e.g. 8G)");
    return v * scale;
}

double available_memory_bytes(const char** limited_by)
{
    double avail = 0.0;
    const char* by = kMachineMemory;
    {
        std::ifstream in("/proc/meminfo");
        std::string key;
        double kb = 0.0;
        std::string unit;
        while (in >> key >> kb >> unit)
            if (key == "MemAvailable:") {
                avail = kb * 1024.0;
                break;
            }
    }
    const double group = cgroup_memory_left("/sys/fs/cgroup", "/proc/self/cgroup");
    if (group >= 0.0 && (avail <= 0.0 || group < avail)) {
        avail = group;
        by = "this process's cgroup memory limit";
    }
    if (const char* limit = std::getenv("CUMULO_MEMORY_LIMIT"); limit && *limit) {
        const double cap = parse_memory_size(limit);
        if (avail <= 0.0 || cap < avail) {
            avail = cap;
            by = "CUMULO_MEMORY_LIMIT";
        }
    }
    if (limited_by) *limited_by = by;
    return avail;
}

namespace {

std::string size_text(double bytes)
{
    std::ostringstream os;
    os.setf(std::ios::fixed);
    os.precision(1);
    if (bytes >= double(1 << 30)) os << bytes / double(1 << 30) << " GiB";
    else os << std::llround(bytes / double(1 << 20)) << " MiB";
    return os.str();
}

} // namespace

void check_memory(double bytes, const std::string& what, const std::string& advice)
{
    const char* by = nullptr;
    const double avail = available_memory_bytes(&by);
    if (avail > 0.0 && bytes > 0.75 * avail) {
        std::string limit = size_text(avail) + " available";
        if (by != kMachineMemory) limit += " (" + std::string(by) + ")";
        throw InputError(what + " would need about " + size_text(bytes) + ", more than 3/4 of the " + limit + "; " +
                         advice);
    }
}

} // namespace cumulo
