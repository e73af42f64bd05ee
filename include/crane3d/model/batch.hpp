// crane3d: evaluating the model over a batch of rows, on several threads when that pays.
//
// One row costs 50-100 ns, starting a thread some microseconds: a batch is split only
// from kMinRowsPerThread rows per thread on. The thread count is a process-wide setting
// (default: the hardware's concurrency), so an application that runs its own threads can
// set it to 1. Needs the platform's thread library (link Threads::Threads).
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <functional>
#include <stdexcept>
#include <thread>
#include <vector>

#include "crane3d/model/crane.hpp"
#include "crane3d/model/errors.hpp"

namespace crane3d {
namespace batch {

// Rows per thread below which splitting costs more than it saves.
constexpr std::ptrdiff_t kMinRowsPerThread = 4096;

namespace detail {
inline std::atomic<int>& threadSetting() {
  static std::atomic<int> n{0};  // 0: the hardware's concurrency
  return n;
}
}  // namespace detail

inline int hardwareThreads() noexcept {
  // cached: hardware_concurrency() reads /sys on every call (glibc), which cost 5 us a call
  // and made one-row evaluations from Python 7x slower
  static const int n = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return n;
}

// The number of threads a large batch is split over.
inline int numThreads() noexcept {
  const int n = detail::threadSetting().load(std::memory_order_relaxed);
  return n > 0 ? n : hardwareThreads();
}

// n >= 1 threads, or 0 for the hardware's concurrency. Throws std::invalid_argument
// otherwise.
inline void setNumThreads(int n) {
  if (n < 0) throw std::invalid_argument("the number of threads must be >= 0");
  detail::threadSetting().store(n, std::memory_order_relaxed);
}

// How many threads a batch of n rows uses.
inline int threadsFor(std::ptrdiff_t n) noexcept {
  const std::ptrdiff_t by_size = std::max<std::ptrdiff_t>(1, n / kMinRowsPerThread);
  return static_cast<int>(std::min<std::ptrdiff_t>(numThreads(), by_size));
}

// The first failing row of a batch (row -1: none).
struct Failure {
  std::ptrdiff_t row = -1;
  DomainStatus status;
  explicit operator bool() const noexcept { return row >= 0; }
};

namespace detail {
// Splits [0, n) into k contiguous chunks and calls run(begin, end, j) for chunk j, chunk 0
// on the calling thread; returns once every thread has joined (also when starting one
// fails: no thread may outlive this frame, they use its workspace).
template <class Run>
void splitChunks(std::ptrdiff_t n, int k, Run&& run) {
  if (k <= 1) {
    run(std::ptrdiff_t{0}, n, 0);
    return;
  }
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(k - 1));
  auto bound = [n, k](int j) { return n * j / k; };
  try {
    for (int j = 1; j < k; ++j)
      pool.emplace_back([&run, &bound, j] { run(bound(j), bound(j + 1), j); });
  } catch (...) {
    for (auto& t : pool) t.join();
    throw;
  }
  run(std::ptrdiff_t{0}, bound(1), 0);
  for (auto& t : pool) t.join();
}
}  // namespace detail

// Calls body(data, i) -> DomainStatus for every row i in [0, n) with one CraneData per
// thread, in contiguous chunks; body must not throw (it may run on another thread). Each chunk
// stops at its first failure; the failure of the lowest row is returned, so the result does not
// depend on the thread count.
template <class Body>
Failure forRows(std::ptrdiff_t n, Body&& body) {
  const int k = threadsFor(n);
  std::vector<Failure> fails(static_cast<std::size_t>(k));
  detail::splitChunks(n, k, [&](std::ptrdiff_t begin, std::ptrdiff_t end, int j) {
    CraneData d;
    for (std::ptrdiff_t i = begin; i < end; ++i) {
      const DomainStatus s = body(d, i);
      if (!s) {
        fails[static_cast<std::size_t>(j)] = Failure{i, s};
        return;
      }
    }
  });
  for (const Failure& f : fails)
    if (f) return f;
  return Failure{};
}

// parallelFor with a workspace per thread: make(j) builds chunk j's, which body(ws, i)
// reuses for every row of the chunk (an integrator's stage workspaces, built once a thread
// rather than once a row). make may throw like body.
template <class Make, class Body>
void parallelForWith(std::ptrdiff_t n, std::ptrdiff_t min_per_thread, Make&& make, Body&& body) {
  const std::ptrdiff_t by_size =
      std::max<std::ptrdiff_t>(1, n / std::max<std::ptrdiff_t>(1, min_per_thread));
  const int k = std::max(1, static_cast<int>(std::min<std::ptrdiff_t>(numThreads(), by_size)));
  std::vector<std::exception_ptr> fails(static_cast<std::size_t>(k));
  detail::splitChunks(n, k, [&](std::ptrdiff_t begin, std::ptrdiff_t end, int j) noexcept {
    try {
      auto&& ws = make(j);
      for (std::ptrdiff_t i = begin; i < end; ++i) body(ws, i);
    } catch (...) {
      fails[static_cast<std::size_t>(j)] = std::current_exception();
    }
  });
  for (const auto& e : fails)
    if (e) std::rethrow_exception(e);
}

// Calls body(i) for every i in [0, n), split over threads from min_per_thread items per
// thread on (for work heavier than one model row, such as whole integration steps). body
// may throw: the exception of the lowest failing index is rethrown once all threads have
// joined, so the outcome does not depend on the thread count.
template <class Body>
void parallelFor(std::ptrdiff_t n, std::ptrdiff_t min_per_thread, Body&& body) {
  parallelForWith(
      n, min_per_thread, [](int) { return 0; }, [&body](int, std::ptrdiff_t i) { body(i); });
}

}  // namespace batch
}  // namespace crane3d
