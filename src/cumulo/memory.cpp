/// @file memory.cpp
#include "cumulo/memory.h"
#include "cumulo/error.h"

#include <fstream>
#include <sstream>

namespace cumulo {

double available_memory_bytes()
{
    std::ifstream in("/proc/meminfo");
    std::string key;
    double kb = 0.0;
    std::string unit;
    while (in >> key >> kb >> unit)
        if (key == "MemAvailable:") return kb * 1024.0;
    return 0.0;
}

void check_memory(double bytes, const std::string& what, const std::string& advice)
{
    const double avail = available_memory_bytes();
    if (avail > 0.0 && bytes > 0.75 * avail) {
        std::ostringstream os;
        os.setf(std::ios::fixed);
        os.precision(1);
        os << what << " would need about " << bytes / double(1 << 30) << " GiB, more than the "
           << avail / double(1 << 30) << " GiB available; " << advice;
        throw InputError(os.str());
    }
}

} // namespace cumulo
