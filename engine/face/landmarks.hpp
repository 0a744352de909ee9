// `dermis landmarks`: feature points for a scan that has none, derived from the generic model.
//
// The generic model is aligned to the scan by a similarity transform: initialised from the two
// models' frames (the forward-most vertex, taken as the nose tip, and the lateral extent), then
// refined by trimmed ICP (closest points on the scan, pairs beyond `trim` times the median
// distance dropped, Umeyama's similarity on the rest, until the transform settles). Each generic
// feature vertex, carried over, is snapped to the closest point of the scan. The points are as
// good as a rigid-plus-scale fit of the generic face: a starting set to check and correct, which
// is how the facefuns test landmarks in tests/data were made (tests/data/landmarks/README.md).
#pragma once

#include <string>
#include <vector>

#include "formats/landmarks.hpp"
#include "kernels/loop_subdivision.hpp"

namespace dermis {

struct AlignSettings {
  std::string scan_path, generic_path, features_path, output_path;
  const TriangleMesh* scan_mesh = nullptr;  // in memory instead of scan_path (which still names it)
  Vec3 up{0, 1, 0}, forward{0, 0, 1};
  int max_iterations = 100;  // trimmed ICP settles in 107-220 on the ICT, rvcg and facefuns faces: reported as not converged
  double trim = 2.5;  // pairs farther than trim x the median distance are dropped
};

struct AlignReport {
  std::vector<Landmark> points;  // in feature order
  int iterations = 0;
  bool converged = false;  // the transform settled before max_iterations
  double last_change = 0;  // largest change of a transform entry in the last iteration
  double scale = 1;              // of the similarity
  double rms = 0;                // of the kept pairs at the end, relative to the scan's diagonal
  double kept_fraction = 0;      // of the generic vertices
  double seconds = 0;
};

AlignReport derive_landmarks(const AlignSettings& s);

}  // namespace dermis
