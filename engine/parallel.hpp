// The TBB-backed ParallelFor for the kernels (kernels/parallel.hpp).
#pragma once

#include <tbb/parallel_for.h>

#include "kernels/parallel.hpp"

namespace dermis {

inline void tbb_for(std::size_t n, std::size_t grain, const ParallelBody& body) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain > 0 ? grain : 1),
                    [&](const tbb::blocked_range<std::size_t>& r) { body(r.begin(), r.end()); });
}

}  // namespace dermis
