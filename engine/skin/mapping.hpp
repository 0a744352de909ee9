// What every search of the capture shares: the settings of one mapping (e, retries, heuristics,
// direction, fallback), the statistics merged across tiles, and the record each vertex ends with.
#pragma once

#include <cstdint>

#include "engine/skin/control.hpp"

namespace dermis {

// Everything the capture needs, built once per control.
struct MappingSettings {
  double expansion = 0;  // absolute e
  // A vertex left without a mapping by the search with e is searched again, from scratch, with
  // 2e, then 4e, ... (`expansion_retries` times): each search is the thesis's exhaustive
  // expanded-box search at that e, and the first that maps the vertex decides.
  int expansion_retries = 4;  // (searches with 2e, 4e, 8e, 16e)
  HeuristicSettings heuristics;
  Direction direction = Direction::kThesis;
  // Last course for a vertex still unmapped after the retries (an extension, not the thesis's):
  // the candidates are the triangles of the subdivided control that descend from the control's
  // own triangle nearest to the vertex and from every triangle sharing a vertex with it, visited
  // in ascending order through the same heuristics. Cheap (one point query and ~200 candidates)
  // where a literal search at a large e visits thousands of triangles per vertex.
  // It runs after the retry with 2^fallback_after e (0: right after the search with e); the
  // retries beyond that run after it, for the few vertices it leaves.
  bool nearest_fallback = false;
  int fallback_after = 4;
};


// Per-vertex capture statistics, merged across tiles.
struct MappingStats {
  std::uint64_t vertices = 0, mapped = 0, inside = 0;
  std::uint64_t candidates = 0;  // (vertex, triangle) pairs in expanded boxes
  std::uint64_t retried = 0;
  std::uint64_t by_fallback = 0;  // vertices mapped only by the nearest fallback
  std::uint64_t out_of_range = 0;  // of those, mapped by its last resort (heuristic 2 waived)
  std::uint64_t polished = 0;      // records moved off the rounded (u, v, d) to rebuild the vertex exactly
  std::uint64_t visited = 0;     // grid list entries visited
  std::uint64_t pruned = 0;      // candidates heuristic 5 rejects by their height alone (not mapped)
  double max_error = 0, sum_error = 0;              // with the chosen direction
  double max_error_thesis = 0, max_error_exact = 0;  // both reconstructions of the chosen mapping
  double sum_error_thesis = 0;
  void merge(const MappingStats& o);
};

// Writes the record of one vertex (best: null when unmapped; t: best's mapping data) and adds it
// to the statistics, with the reconstruction error of the other direction. With the exact
// direction the record is polished (polished_record) against `control`'s triangle, so that the
// rebuild on the unmodified control gives the vertex's own float coordinates wherever float
// u, v, d can.
// `cache`, when given, keeps the last triangle's rebuild frame for the next call (consecutive
// vertices of a tile, in Morton order, mostly map to one triangle); one per thread and control.
struct FrameCache {
  TriangleIndex triangle = kNoTriangle;
  RebuildFrame frame;
};
void record_mapping(const Control& control, const Candidate* best, const MappingTriangle* t, const float* p,
                    Direction chosen, bool retried, MappingStats* s, MappingRecord* out, FrameCache* cache = nullptr);

// The float record (triangle, u, v, d) whose rebuild along the exact direction on `control`
// (reconstruct_point, as `dermis reconstruct` computes it) comes closest to p: the candidate's
// (u, v, d) refined by Newton steps in double, rounded, then the neighbouring floats tried when
// the rounded rebuild still misses p's coordinates. `error`: the distance to p of the rebuild stored as float.
MappingRecord polished_record(const Control& control, const Candidate& best, const float* p, double* error, bool* moved,
                              FrameCache* cache = nullptr);

}  // namespace dermis
