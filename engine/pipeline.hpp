// Ordered pipelines over TBB (tbb::parallel_pipeline): items produced serially, worked on in
// parallel, consumed in production order, with a bounded number in flight.
#pragma once

#include <tbb/parallel_pipeline.h>

#include <atomic>
#include <exception>
#include <memory>
#include <mutex>
#include <unordered_map>

#include "formats/error.hpp"
#include "formats/interrupt.hpp"

namespace dermis {

// Items in flight through a tbb::parallel_pipeline, owned here: a pipeline cancelled by an
// exception (bad input, an interrupt) does not destroy the items between its filters, so they
// travel as raw pointers and the pool frees whatever is left when it goes out of scope.
template <class T>
class InFlight {
 public:
  T* add(std::unique_ptr<T> p) {
    std::lock_guard<std::mutex> g(m_);
    T* raw = p.get();
    items_.emplace(raw, std::move(p));
    return raw;
  }
  void done(T* p) {
    std::unique_ptr<T> gone;
    std::lock_guard<std::mutex> g(m_);
    auto it = items_.find(p);
    gone = std::move(it->second);
    items_.erase(it);
  }

 private:
  std::mutex m_;
  std::unordered_map<T*, std::unique_ptr<T>> items_;
};

// A pipeline of items of type T: produce(T&) fills the next one (false: no more), serially;
// work(T&) runs in parallel; consume(T&) sees them in production order. At most `tokens` in
// flight; an interrupt stops it between items (Interrupted).
//
// No exception crosses TBB: the first one a stage throws is kept, the producer stops, the items
// in flight skip their work and consumption, and it is rethrown once the pipeline has drained.
// (oneTBB 2021.8's cancellation of a pipeline by an exception from a filter could crash in
// cancel_group_execution: seen as SIGSEGV on Ctrl-C of a one-thread capture.)
template <class T, class Produce, class Work, class Consume>
void run_in_order(std::size_t tokens, Produce&& produce, Work&& work, Consume&& consume) {
  InFlight<T> in_flight;
  std::mutex failure_mutex;
  std::exception_ptr failure;
  std::atomic<bool> failed{false};
  const auto fail = [&] {
    std::lock_guard<std::mutex> g(failure_mutex);
    if (!failure) failure = std::current_exception();
    failed.store(true, std::memory_order_relaxed);
  };
  tbb::parallel_pipeline(
      tokens,
      tbb::make_filter<void, T*>(tbb::filter_mode::serial_in_order,
                                 [&](tbb::flow_control& fc) -> T* {
                                   if (failed.load(std::memory_order_relaxed) || interrupt_requested()) {
                                     fc.stop();
                                     return nullptr;
                                   }
                                   try {
                                     auto item = std::make_unique<T>();
                                     if (!produce(*item)) {
                                       fc.stop();
                                       return nullptr;
                                     }
                                     return in_flight.add(std::move(item));
                                   } catch (...) {
                                     fail();
                                     fc.stop();
                                     return nullptr;
                                   }
                                 }) &
          tbb::make_filter<T*, T*>(tbb::filter_mode::parallel,
                                   [&](T* item) {
                                     if (!failed.load(std::memory_order_relaxed)) try {
                                         work(*item);
                                       } catch (...) {
                                         fail();
                                       }
                                     return item;
                                   }) &
          tbb::make_filter<T*, void>(tbb::filter_mode::serial_in_order, [&](T* item) {
            if (!failed.load(std::memory_order_relaxed)) try {
                consume(*item);
              } catch (...) {
                fail();
              }
            in_flight.done(item);
          }));
  if (failure) std::rethrow_exception(failure);
  throw_if_interrupted();
}

}  // namespace dermis
