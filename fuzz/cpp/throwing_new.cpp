/// @file throwing_new.cpp
/// @brief The global operator new as the C++ standard has it (std::bad_alloc
///        when memory cannot be had), for fuzz_vdb under ASan.
///
/// OpenVDB's stream readers allocate whatever a block of a corrupt file
/// claims (io::bloscFromStream, the tree's buffers). In a normal build an
/// impossible size throws std::bad_alloc, which cumulo::io::read_vdb reports
/// as an unreadable file. ASan's own operator new aborts instead, even with
/// allocator_may_return_null=1, so under ASan every such input would be a
/// "crash" and the target would find nothing else. These definitions replace
/// ASan's (fuzz_vdb links the shared ASan runtime, so the executable's
/// operator new interposes on it, for libopenvdb.so too) and allocate through
/// malloc, which ASan still checks and which returns null over
/// max_allocation_size_mb (scripts/fuzz.sh sets it): the size at which
/// libFuzzer's -malloc_limit_mb would otherwise call it a finding. ASan keeps
/// every other check (overflows, use after free, double free); what is lost
/// is only new/delete vs malloc/free mismatch reports.
#include <cstdlib>
#include <new>

void* operator new(std::size_t n)
{
    if (void* p = std::malloc(n ? n : 1)) return p;
    throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return ::operator new(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return std::malloc(n ? n : 1); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return std::malloc(n ? n : 1); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
