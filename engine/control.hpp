// The control model as the engine uses it: Loop-subdivided, with vertex normals, a
// fingerprint of its structure, and (for capture) per-triangle mapping data and the candidate grid.
#pragma once

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "engine/candidate_grid.hpp"
#include "formats/skin.hpp"
#include "kernels/loop_subdivision.hpp"
#include "kernels/mapping.hpp"
#include "kernels/normals.hpp"

namespace dermis {

class SurfaceQuery;  // engine/compare.hpp

struct Control {
  TriangleMesh base;           // as given, before subdivision (the nearest fallback's index)
  TriangleMesh mesh;           // after subdivision
  Buffer<float> normals;  // unit vertex normals, 3 per vertex
  ControlFingerprint fingerprint;
  double diagonal = 0;
  double size = 0;            // sqrt of the surface area (rotation-invariant length)
  double mean_edge = 0;       // after subdivision
  double base_mean_edge = 0;  // of the control as given, before subdivision
  NormalWeighting weighting = NormalWeighting::kEqual;
  int levels = 0;
  // A closest-point query over a mesh equal to `base` that the caller already has (it must
  // outlive the control's mappers); null: the nearest fallback builds its own.
  const SurfaceQuery* base_query = nullptr;
};

// Checks indices against the vertex count (a reader's job, repeated for meshes built in memory).
void validate_mesh(const TriangleMesh& m, const std::string& name);

ControlFingerprint fingerprint_of(const TriangleMesh& m);

// Subdivides `base` `levels` times (Loop) and computes normals and fingerprint.
Control prepare_control(const TriangleMesh& base, int levels, NormalWeighting weighting);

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

struct MappingStats;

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

// Per-vertex capture statistics, merged across tiles.
struct MappingStats {
  std::uint64_t vertices = 0, mapped = 0, inside = 0;
  std::uint64_t candidates = 0;  // (vertex, triangle) pairs in expanded boxes
  std::uint64_t retried = 0;
  std::uint64_t by_fallback = 0;  // vertices mapped only by the nearest fallback
  std::uint64_t visited = 0;     // grid list entries visited     // vertices mapped only by a search with a larger e
  double max_error = 0, sum_error = 0;              // with the chosen direction
  double max_error_thesis = 0, max_error_exact = 0;  // both reconstructions of the chosen mapping
  double sum_error_thesis = 0;
  void merge(const MappingStats& o);
};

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

// Writes the record of one vertex (best: null when unmapped; t: best's mapping data) and adds it
// to the statistics, with the reconstruction error of the other direction.
void record_mapping(const Candidate* best, const MappingTriangle* t, const float* p, Direction chosen, bool retried,
                    MappingStats* s, MappingRecord* out);

// The search boxes of one triangle (at most kMaxSearchSlices): its expanded box clipped to where
// heuristic 2 can pass, in height slices (kernels/mapping.hpp: accepted_region_boxes). A point
// outside all of them is rejected by heuristic 2 whatever the incumbent.
constexpr int kMaxSearchSlices = 8;
int search_slices(const MappingTriangle& t, const Box3& expanded, const HeuristicSettings& heuristics, Box3* out);

// The search grid of one expansion (exposed for tests and benchmarks).
CandidateGrid build_candidate_grid(const Control& control, const std::vector<MappingTriangle>& triangles,
                                   double expansion, const HeuristicSettings& heuristics);

std::vector<MappingTriangle> mapping_triangles(const Control& control);

}  // namespace dermis
