// The engine's one way into TBB's loops (no file calls tbb::parallel_for itself), and the
// TBB-backed ParallelFor that the kernels take (kernels/parallel.hpp).
#pragma once

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <cstddef>
#include <utility>

#include "kernels/parallel.hpp"

namespace dermis {

// A chunk [begin, end) of a parallel loop.
struct IndexRange {
  std::size_t first = 0, last = 0;
  std::size_t begin() const { return first; }
  std::size_t end() const { return last; }
  std::size_t size() const { return last - first; }
};

// body(IndexRange) over chunks covering [0, n) exactly once each, chunks of about `grain` or more
// (TBB's blocked_range with its default partitioner).
template <class Body>
void parallel_for(std::size_t n, std::size_t grain, Body&& body) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain > 0 ? grain : 1),
                    [&](const tbb::blocked_range<std::size_t>& r) { body(IndexRange{r.begin(), r.end()}); });
}

// body(i) for every i in [0, n), in parallel.
template <class Body>
void parallel_each(std::size_t n, Body&& body) {
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) { body(i); });
}

// The kernels' ParallelFor (kernels/parallel.hpp) on TBB.
inline void tbb_for(std::size_t n, std::size_t grain, const ParallelBody& body) {
  parallel_for(n, grain, [&](const IndexRange& r) { body(r.begin(), r.end()); });
}

// Runs f() to its end on TBB's threads, apart from the calling task: a cancellation of the
// caller's task group (a pipeline stopped by bad input further on) does not reach into it, and
// the waiting thread takes none of the caller's other tasks meanwhile (which could re-enter f's
// caller). For one-time builds (an Embree scene) made from inside a parallel stage.
template <class F>
void run_isolated(F&& f) {
  tbb::this_task_arena::isolate([&] {
    tbb::task_group_context own(tbb::task_group_context::isolated);
    tbb::task_group group(own);
    group.run_and_wait([&] { f(); });
  });
}

}  // namespace dermis
