// SIGINT / SIGTERM handling: the handler only sets a flag; long loops poll it and throw
// Interrupted, so destructors remove uncommitted outputs.
#pragma once

namespace dermis {

void install_interrupt_handlers();
bool interrupt_requested();
void throw_if_interrupted();  // throws Interrupted

}  // namespace dermis
