/// @file uninitialized.h
/// @brief An allocator for std::vector whose resize() leaves new elements
///        default-initialised (for float: uninitialised) instead of zeroing
///        them: for big buffers (bricks, frames) that a parallel loop fills
///        right after, where value initialisation would zero hundreds of
///        MiB on one thread first.
#pragma once
#include <memory>
#include <new>
#include <utility>

namespace cumulo {

template <typename T>
struct UninitializedAllocator : std::allocator<T> {
    template <typename U>
    struct rebind {
        using other = UninitializedAllocator<U>;
    };
    UninitializedAllocator() = default;
    template <typename U>
    UninitializedAllocator(const UninitializedAllocator<U>&) noexcept
    {}
    template <typename U>
    void construct(U* p) noexcept(noexcept(U()))
    {
        ::new (static_cast<void*>(p)) U;
    }
    template <typename U, typename... Args>
    void construct(U* p, Args&&... args)
    {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
};

} // namespace cumulo
