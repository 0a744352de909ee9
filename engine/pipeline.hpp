// Ordered pipelines over TBB (tbb::parallel_pipeline): items produced serially, worked on in
// parallel, consumed in production order, with a bounded number in flight.
#pragma once

#include <tbb/parallel_pipeline.h>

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
template <class T, class Produce, class Work, class Consume>
void run_in_order(std::size_t tokens, Produce&& produce, Work&& work, Consume&& consume) {
  InFlight<T> in_flight;
  tbb::parallel_pipeline(
      tokens,
      tbb::make_filter<void, T*>(tbb::filter_mode::serial_in_order,
                                 [&](tbb::flow_control& fc) -> T* {
                                   if (interrupt_requested()) throw Interrupted();
                                   auto item = std::make_unique<T>();
                                   if (!produce(*item)) {
                                     fc.stop();
                                     return nullptr;
                                   }
                                   return in_flight.add(std::move(item));
                                 }) &
          tbb::make_filter<T*, T*>(tbb::filter_mode::parallel,
                                   [&](T* item) {
                                     work(*item);
                                     return item;
                                   }) &
          tbb::make_filter<T*, void>(tbb::filter_mode::serial_in_order, [&](T* item) {
            consume(*item);
            in_flight.done(item);
          }));
}

}  // namespace dermis
