// The thesis's bins, swept triangle by triangle (section 4.3.1), for controls denser than the scan.
//
// The grid search (engine/skin/grid_search.hpp, Mapper) indexes the control: its build costs about a
// microsecond and 200 bytes per control triangle, which dominates when the control has more
// triangles than the scan has vertices (a 3D skin on a high-resolution model subdivided twice:
// ~15M triangles for a 1M-vertex scan). The sweep indexes the scan's vertices instead, with a
// uniform grid, and visits every control triangle in ascending order: the vertices inside its
// expanded box are its bin. Each (vertex, triangle) pair that passes map_point is kept, then each
// vertex runs the sequential heuristics over its pairs in ascending triangle order: exactly the
// literal procedure, and so exactly the grid search's result (tests compare the three). Per-
// triangle mapping data is computed on the fly, so the control costs only its mesh and normals.
//
// Vertices the pass with e leaves unmapped take part in a pass with 2e, then 4e, ... (the same
// retries as the grid search); each pass sweeps the control again, for the remaining vertices.
// The control is visited in runs of 16 triangles (for a Loop-subdivided control, the children of
// one coarser triangle): a run whose expanded box holds no vertex is skipped; a run with few
// vertices near gathers them once for its 16 triangles; a crowded run (the wide retries) keeps
// only the vertices inside a cone bounding its triangles' heuristic-2 regions
// (kernels/mapping.hpp: region_cone), looking only in the part of its box the cone reaches
// (region_cone_box). Blocks of 2048 runs with no vertex near are skipped whole. None of this
// changes a pair: a vertex it leaves out would be rejected by heuristic 2 whatever the incumbent.
#pragma once

#include "engine/skin/mapping.hpp"
#include "engine/skin/nearest_fallback.hpp"

namespace dermis {

class SweepMapper {
 public:
  SweepMapper(const Control& control, const MappingSettings& settings);
  // Maps n vertices (packed xyz) to records; accumulates stats. Runs in parallel inside.
  void map(const float* xyz, std::size_t n, MappingRecord* out, MappingStats* stats) const;

 private:
  // One pass at expansion e for the vertices `ids`: sets best[k] / have[k] for ids[k].
  void pass(const float* xyz, const std::vector<std::uint32_t>& ids, double e, std::vector<Candidate>* best,
            std::vector<char>* have, MappingStats* s) const;
  const Control& control_;
  MappingSettings settings_;
  // Bounding box of each run of kCluster consecutive triangles: a pass skips a run whose box,
  // expanded by e, holds no point, which is most of the control when few points remain.
  static constexpr std::size_t kCluster = 16;
  std::vector<Box3> clusters_;
  // The same over blocks of kBlock triangles (a pass's unit of parallel work).
  static constexpr std::size_t kBlock = std::size_t(1) << 15;  // a multiple of kCluster
  std::vector<Box3> blocks_;
  NearestFallback fallback_;
};

}  // namespace dermis
