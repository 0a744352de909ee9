// The one clock of the engine's reports, the bench and the program: wall-clock seconds since a
// time point.
#pragma once

#include <chrono>

namespace dermis {

using Clock = std::chrono::steady_clock;
inline double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

}  // namespace dermis
