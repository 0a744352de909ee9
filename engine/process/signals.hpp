// The program's signal handlers: SIGINT and SIGTERM request an interrupt (formats/interrupt.hpp),
// which the library turns into Interrupted at its next check; the program exits 130 or 143.
#pragma once

namespace dermis {

void install_interrupt_handlers();
// The signal that requested the interrupt (SIGINT or SIGTERM), 0 when none.
int interrupt_signal();

}  // namespace dermis
