// The process-wide interrupt request the library polls.
#include "formats/interrupt.hpp"

#include <atomic>

#include "formats/error.hpp"

namespace dermis {

namespace {
std::atomic<bool> g_interrupted{false};  // process-wide by nature, as the signals that set it
static_assert(std::atomic<bool>::is_always_lock_free, "request_interrupt must be async-signal-safe");
}  // namespace

void request_interrupt() { g_interrupted.store(true); }
bool interrupt_requested() { return g_interrupted.load(std::memory_order_relaxed); }
void throw_if_interrupted() {
  if (interrupt_requested()) throw Interrupted();
}

}  // namespace dermis
