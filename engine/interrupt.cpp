#include "engine/interrupt.hpp"

#include <atomic>
#include <csignal>

#include "formats/error.hpp"

namespace dermis {

namespace {
std::atomic<bool> g_interrupted{false};  // process-wide by nature: signals are
extern "C" void on_signal(int) { g_interrupted.store(true); }
}  // namespace

void install_interrupt_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}
bool interrupt_requested() { return g_interrupted.load(std::memory_order_relaxed); }
void throw_if_interrupted() {
  if (interrupt_requested()) throw Interrupted();
}

}  // namespace dermis
