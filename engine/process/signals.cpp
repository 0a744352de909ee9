// SIGINT and SIGTERM handlers that request an interrupt.
#include "engine/process/signals.hpp"

#include <atomic>
#include <csignal>

#include "formats/interrupt.hpp"

namespace dermis {

namespace {
std::atomic<int> g_signal{0};
extern "C" void on_signal(int sig) {
  g_signal.store(sig);
  request_interrupt();
}
}  // namespace

void install_interrupt_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  // A parent may have started us with them blocked; a signal already pending is delivered now,
  // to the handler.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  sigprocmask(SIG_UNBLOCK, &set, nullptr);
}

int interrupt_signal() { return g_signal.load(); }

}  // namespace dermis
