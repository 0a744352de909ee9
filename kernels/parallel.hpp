// A loop the caller may run in parallel. Kernels stay free of any threading library: a kernel
// that can split its work takes a ParallelFor and calls it with a body over [begin, end); the
// engine passes one backed by TBB (engine/parallel.hpp), everything else gets the serial one.
// Kernels only hand it bodies whose chunks write disjoint outputs, so results do not depend on
// how the range is split or on the number of threads.
#pragma once

#include <cstddef>
#include <functional>

namespace dermis {

using ParallelBody = std::function<void(std::size_t begin, std::size_t end)>;
// Calls body over chunks covering [0, n) exactly once each, chunks of about `grain` or more.
using ParallelFor = std::function<void(std::size_t n, std::size_t grain, const ParallelBody& body)>;

inline void serial_for(std::size_t n, std::size_t /*grain*/, const ParallelBody& body) {
  if (n > 0) body(0, n);
}

}  // namespace dermis
