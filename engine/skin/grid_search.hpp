// The capture's default search (section 4.3.1), built per spatial tile: the control's triangles
// whose expanded box reaches the tile's vertices, found through a coarse grid over the whole
// control (engine/spatial/triangle_bins.hpp), get their mapping data and a candidate grid
// (engine/skin/candidate_grid.hpp) for that tile alone, indexed by the part of their expanded box
// where heuristic 2 can pass. The vertices the search with e leaves are searched again with 2e,
// 4e, ... the same way, over the box of those vertices only; then the nearest fallback. A control
// of any density costs the coarse grid (about 4 bytes per triangle) and, per tile in flight, the
// structures of the triangles that can reach it.
#pragma once

#include <memory>
#include <vector>

#include "engine/skin/candidate_grid.hpp"
#include "engine/skin/mapping.hpp"
#include "engine/skin/nearest_fallback.hpp"
#include "engine/spatial/triangle_bins.hpp"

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
  // Bytes held for the whole control (the coarse grid); per-tile structures come and go.
  std::size_t memory_bytes() const;

  // The search structures of one tile: the triangles whose box expanded by `expansion` meets
  // `box`, ascending, their mapping data, and their candidate grid (local indices). With the
  // tile's points (packed xyz, all inside `box`), search boxes that hold none of them are left
  // out (the points' counts on a coarse lattice, summed over each box: no point is missed).
  struct Local {
    std::vector<TriangleIndex> ids;
    std::vector<MappingTriangle> triangles;
    std::vector<RangeFilter> filters;  // per triangle: heuristic 2's cheap necessary test
    CandidateGrid grid;
  };
  Local local_search(const Box3& box, double expansion, const float* points = nullptr, std::size_t n = 0) const;

 private:
  // The retries: the literal bins over the triangles near the points left[] (indices into
  // `points`, packed xyz), swept in ascending order; records the mapped ones, keeps the rest.
  void sweep(const float* points, std::vector<std::uint32_t>* left, double expansion, MappingRecord* records,
             MappingStats* s) const;
  // The incumbent after every candidate of p, and its index in `local`.
  bool map_with(const Local& local, const float* p, Candidate* best, std::uint32_t* best_local, MappingStats* s) const;
  const Control& control_;
  MappingSettings settings_;
  TriangleBins bins_;
  NearestFallback fallback_;
};

// The search boxes of one triangle (at most kMaxSearchSlices): its expanded box clipped to where
// heuristic 2 can pass, in height slices (kernels/mapping.hpp: accepted_region_boxes). A point
// outside all of them is rejected by heuristic 2 whatever the incumbent.
constexpr int kMaxSearchSlices = 8;
int search_slices(const MappingTriangle& t, const Box3& expanded, const HeuristicSettings& heuristics, Box3* out);


}  // namespace dermis
