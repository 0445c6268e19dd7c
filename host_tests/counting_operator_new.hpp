// A counting replacement of the global operator new / delete (every form: plain, array, sized,
// aligned), for the tests that prove a code path allocates nothing.
//
// This header DEFINES the replacement functions (a replacement may not be inline). Include it in
// exactly one translation unit per test executable: each host test is one test_*.cpp, so include it
// there and in no other header. A second inclusion in the same executable fails at link time
// (multiple definition of operator new).
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <new>

namespace elbowcal::test {

/// Allocations through the global operator new, any form, any thread, since the program started.
inline std::atomic<uint64_t> g_heap_allocations{0};

inline uint64_t heap_allocations() { return g_heap_allocations.load(std::memory_order_relaxed); }

/// The allocations made between its construction and count().
class AllocationCounter {
 public:
  AllocationCounter() : start_(heap_allocations()) {}
  uint64_t count() const { return heap_allocations() - start_; }

 private:
  uint64_t start_;
};

namespace counting_detail {
// Out of line, so that GCC does not pair an inlined malloc/free with a new-expression and warn
// (-Wmismatched-new-delete false positive at -O2).
__attribute__((noinline)) inline void* allocate(std::size_t size) {
  g_heap_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) inline void* allocate_aligned(std::size_t size, std::align_val_t align) {
  g_heap_allocations.fetch_add(1, std::memory_order_relaxed);
  const std::size_t a = static_cast<std::size_t>(align);
  if (void* p = std::aligned_alloc(a, (size + a - 1) / a * a)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) inline void release(void* p) noexcept { std::free(p); }
}  // namespace counting_detail

}  // namespace elbowcal::test

void* operator new(std::size_t size) { return elbowcal::test::counting_detail::allocate(size); }
void* operator new[](std::size_t size) { return elbowcal::test::counting_detail::allocate(size); }
void* operator new(std::size_t size, std::align_val_t align) {
  return elbowcal::test::counting_detail::allocate_aligned(size, align);
}
void* operator new[](std::size_t size, std::align_val_t align) {
  return elbowcal::test::counting_detail::allocate_aligned(size, align);
}
void operator delete(void* p) noexcept { elbowcal::test::counting_detail::release(p); }
void operator delete[](void* p) noexcept { elbowcal::test::counting_detail::release(p); }
void operator delete(void* p, std::size_t) noexcept { elbowcal::test::counting_detail::release(p); }
void operator delete[](void* p, std::size_t) noexcept { elbowcal::test::counting_detail::release(p); }
void operator delete(void* p, std::align_val_t) noexcept { elbowcal::test::counting_detail::release(p); }
void operator delete[](void* p, std::align_val_t) noexcept { elbowcal::test::counting_detail::release(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  elbowcal::test::counting_detail::release(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  elbowcal::test::counting_detail::release(p);
}
