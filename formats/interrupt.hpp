// Cancellation of a long run. The library polls interrupt_requested() at the points where it can
// stop cleanly and throws Interrupted (formats/error.hpp), so destructors remove uncommitted
// outputs; every output's commit (formats/atomic_file.hpp) checks it last, so no verb writes an
// output once an interrupt was requested. Who requests it is the program's business (engine/process/signals.hpp: SIGINT,
// SIGTERM); request_interrupt() is async-signal-safe (a lock-free atomic store).
#pragma once

namespace dermis {

void request_interrupt();
bool interrupt_requested();
void throw_if_interrupted();  // throws Interrupted

}  // namespace dermis
