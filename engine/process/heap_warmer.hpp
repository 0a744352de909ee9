// Faults in part of the heap ahead of use, in idle time.
//
// On the virtual machines these runs meet (CI boxes, cloud workers) the first write to a page
// of fresh memory costs far more than the write: the guest kernel zeroes it and the host backs
// it, 0.3-1.9 s per GiB measured on a 2-core Firecracker VM, against 0.05 s to write it again.
// A run whose peak comes late (the face hierarchy's 3D skin on the high level subdivided twice,
// about 0.75 GB for the bench face) pays that cost on its critical path, while the early steps
// leave a core idle. A HeapWarmer allocates a block of the expected size on a thread of the
// lowest priority, writes one byte per page, and frees it: with the heap kept (engine/
// huge_pages.hpp: no trimming, one arena, no separate mappings) the later arrays are carved
// from those pages. The bench face's hierarchy, interleaved runs: 7.6-8.7 s against 8.1-9.2 s;
// peak RSS 0.92-1.11 GB against 0.96-1.03 GB (where later arrays land in the freed block varies).
//
// It does nothing when the heap returns freed memory to the system (the pages would be lost),
// for less than 64 MB, or with DERMIS_NO_WARM set (for comparisons). It takes at most a quarter
// of the machine's memory. Destruction (or join) waits for it; an early exit (destruction
// first) stops it between pages.
#pragma once

#include <atomic>
#include <cstddef>
#include <thread>

namespace dermis {

class HeapWarmer {
 public:
  explicit HeapWarmer(std::size_t bytes);
  ~HeapWarmer();
  HeapWarmer(const HeapWarmer&) = delete;
  HeapWarmer& operator=(const HeapWarmer&) = delete;
  // Waits until the block is written and freed (before the step that needs the memory).
  void join();
  bool started() const { return thread_.joinable() || joined_; }

 private:
  std::atomic<bool> stop_{false};
  std::thread thread_;
  bool joined_ = false;
};

}  // namespace dermis
