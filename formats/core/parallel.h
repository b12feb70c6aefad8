#pragma once
// A minimal parallel loop: [0, n) cut into chunks that `threads` workers take in turn (the calling thread is one of
// them). The first exception thrown by `body` stops the others from taking new chunks and is rethrown. Results are
// deterministic when `body` writes only to its own indices.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace geoloc {

// threads <= 0: the hardware concurrency.
inline int ResolveThreads(int threads) {
  return threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

// body(begin, end) for consecutive chunks of `chunk` indices.
template <typename Body>
void ParallelFor(size_t n, int threads, size_t chunk, const Body& body) {
  chunk = std::max<size_t>(1, chunk);
  std::atomic<size_t> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  std::atomic<bool> failed{false};
  auto work = [&]() {
    while (!failed) {
      const size_t begin = next.fetch_add(chunk);
      if (begin >= n) return;
      try {
        body(begin, std::min(n, begin + chunk));
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        failed = true;
      }
    }
  };
  const int t = std::min<int>(ResolveThreads(threads), static_cast<int>((n + chunk - 1) / chunk));
  std::vector<std::thread> pool;
  for (int i = 1; i < t; ++i) pool.emplace_back(work);
  work();
  for (std::thread& th : pool) th.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace geoloc
