// The last course for a vertex the expanded-box searches leave unmapped (an extension, not the
// thesis's; MappingSettings::nearest_fallback): the subdivided triangles of the control's
// triangle nearest to the vertex and of two rings of vertex-adjacent triangles around it, visited
// in ascending order through the same heuristics.
#pragma once

#include <memory>
#include <mutex>
#include <vector>

#include "engine/skin/mapping.hpp"

namespace dermis {

// The nearest fallback's search (MappingSettings::nearest_fallback), shared by every search
// path. Built on first use, thread-safe.
class NearestFallback {
 public:
  explicit NearestFallback(const Control& control);
  ~NearestFallback();
  NearestFallback(const NearestFallback&) = delete;
  NearestFallback& operator=(const NearestFallback&) = delete;
  // Maps p through the heuristics over its fallback candidates; false when none is accepted.
  bool map(const float* p, const MappingSettings& settings, Candidate* best, MappingStats* s) const;
  // map() for the points ids[k] (packed xyz), in parallel: best[ids[k]] and have[ids[k]] are set
  // for each point accepted, to map()'s result.
  void map_many(const float* xyz, const std::vector<std::uint32_t>& ids, const MappingSettings& settings, Candidate* best,
                char* have, MappingStats* s) const;

 private:
  struct Impl;
  const Impl& ready() const;
  const Control& control_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dermis
