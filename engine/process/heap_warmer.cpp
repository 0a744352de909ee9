// The heap warmer's low-priority thread.
#include "engine/process/heap_warmer.hpp"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cstdlib>
#include <system_error>

#include "engine/process/huge_pages.hpp"

namespace dermis {

HeapWarmer::HeapWarmer(std::size_t bytes) {
  constexpr std::size_t kMin = std::size_t(64) << 20;
  if (bytes < kMin || !heap_keeps_freed_pages() || std::getenv("DERMIS_NO_WARM")) return;
  // Never more than a quarter of the machine's memory.
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
  if (pages > 0 && page > 0 && bytes > std::size_t(pages) / 4 * std::size_t(page)) bytes = std::size_t(pages) / 4 * std::size_t(page);
  // A machine that cannot start the thread runs without it.
  try {
    thread_ = std::thread([this, bytes] {
      // The lowest priority: it runs when a core would otherwise idle (a thread's own nice value
      // on Linux; failure only costs the overlap).
      ::setpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)), 19);
      char* block = static_cast<char*>(std::malloc(bytes));
      if (!block) return;
      for (std::size_t i = 0; i < bytes && !stop_.load(std::memory_order_relaxed); i += 4096)
        reinterpret_cast<volatile char*>(block)[i] = 0;
      std::free(block);
    });
  } catch (const std::system_error&) {
  }
}

void HeapWarmer::join() {
  if (thread_.joinable()) {
    thread_.join();
    joined_ = true;
  }
}

HeapWarmer::~HeapWarmer() {
  stop_ = true;
  join();
}

}  // namespace dermis
