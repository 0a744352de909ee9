// The capture's default search (section 4.3.1): the control's triangles indexed in a candidate
// grid (engine/skin/candidate_grid.hpp) by the part of their expanded box where heuristic 2 can
// pass; retries with 2e, 4e, ... through an Embree BVH; then the nearest fallback.
#pragma once

#include <memory>
#include <vector>

#include "engine/skin/candidate_grid.hpp"
#include "engine/skin/mapping.hpp"
#include "engine/skin/nearest_fallback.hpp"

namespace dermis {

class Mapper {
 public:
  Mapper(const Control& control, const MappingSettings& settings);
  // Maps n vertices (packed xyz) to records; accumulates stats.
  void map(const float* xyz, std::size_t n, MappingRecord* out, MappingStats* stats) const;
  // The same vertex with the literal thesis procedure: every triangle's expanded box tested.
  // (The brute-force reference the tests compare the grid against.)
  static void map_brute_force(const Control& control, const MappingSettings& settings, const float* xyz,
                              std::size_t n, MappingRecord* out);
  Mapper(const Mapper&) = delete;
  Mapper& operator=(const Mapper&) = delete;
  ~Mapper();
  // The search grid of expansion e.
  const CandidateGrid& grid() const { return grid_; }
  std::size_t memory_bytes() const;

 private:
  bool map_with_grid(const float* p, Candidate* best, MappingStats* s) const;
  bool map_with_retry(const float* p, double expansion, Candidate* best, MappingStats* s) const;
  struct Retry;
  const Control& control_;
  MappingSettings settings_;
  std::vector<MappingTriangle> triangles_;
  CandidateGrid grid_;
  std::unique_ptr<Retry> retry_;  // Embree BVH over the control for the searches with 2e, 4e, ...
  NearestFallback fallback_;
};

// The search boxes of one triangle (at most kMaxSearchSlices): its expanded box clipped to where
// heuristic 2 can pass, in height slices (kernels/mapping.hpp: accepted_region_boxes). A point
// outside all of them is rejected by heuristic 2 whatever the incumbent.
constexpr int kMaxSearchSlices = 8;
int search_slices(const MappingTriangle& t, const Box3& expanded, const HeuristicSettings& heuristics, Box3* out);

// The search grid of one expansion (exposed for tests and benchmarks).
CandidateGrid build_candidate_grid(const Control& control, const std::vector<MappingTriangle>& triangles,
                                   double expansion, const HeuristicSettings& heuristics);

}  // namespace dermis
