// `dermis fit`: the feature-based model (thesis 3.2). The generic model is deformed by RBF
// networks (kernels/rbf.hpp) whose centers are its feature vertices and whose targets are the
// scan's feature points, matched by name.
//
// Scan feature points: those given in the landmark file are used as given; minor points the
// scan lacks are placed (3.2.1): a similarity transform (Umeyama 1991) fitted from the generic
// major points to the given major points (all given points when fewer than 3 majors are given)
// carries the generic feature vertex over, and the result is snapped to the closest point of the
// scan surface. Major points the scan lacks are skipped. Checks: at least 4 given usable points, no
// given point farther from the scan surface than `max_off_surface` of the scan's diagonal.
#pragma once

#include <string>
#include <vector>

#include "formats/landmarks.hpp"
#include "kernels/loop_subdivision.hpp"
#include "kernels/rbf.hpp"

namespace dermis {

struct FitSettings {
  std::string generic_path, features_path, scan_path, landmarks_path, output_path;
  std::string placed_path;  // optional: where to write the scan feature points used (given + placed)
  // optional: where to write every feature point as it lies on the feature-based model (the
  // nose axis of refine reads them; dermis hierarchy writes feature_points_on_model.csv)
  std::string on_model_path;
  RbfMode mode = RbfMode::kPositions;
  // Rings of border extension (kernels/border.hpp) added to the fitted model, each `border_width`
  // boundary-edge lengths wide (0, the default: the thesis's feature-based model as it is;
  // dermis hierarchy adds 4, so the levels reach past a scan's border).
  int border_rings = 0;
  double border_width = 1.0;
  // The rings laid on the scan: each spoke walked on the scan from its border vertex (by the
  // refinement's rays, or on the surface under the chin) and ended half a ring past where the scan
  // does (engine/face/fit.cpp), so the rings cover the scan past the model's border without
  // reaching far past the scan's. Off: flat rings in the border's plane.
  bool border_on_scan = true;
  Vec3 up{0, 1, 0}, forward{0, 0, 1};  // the model's frame (the rings' walks follow its center axis)
  double max_off_surface = 0.02;  // a given landmark farther than this x scan diagonal is an error
};

struct FitReport {
  TriangleMesh model;  // the feature-based model as written
  std::vector<std::string> given, placed, skipped_major, unknown;  // by name
  std::vector<Landmark> targets;  // the scan feature points used, in feature order
  std::size_t generic_vertices = 0, generic_triangles = 0;
  double center_residual = 0;        // max |R(x_j) - X'_j|
  double max_landmark_distance = 0;  // of the given points to the scan surface
  double scan_diagonal = 0;
  std::size_t spokes_on_scan = 0;  // border spokes walked on the scan
  std::size_t spokes_by_rays = 0;  // of those, walked by the refinement's rays
  double seconds = 0;
};

FitReport fit_feature_model(const FitSettings& s);

// The same with the scan already in memory, with a closest-point query over it (a pipeline that
// uses the scan again); scan_path then only names it in errors.
class SurfaceQuery;
struct TriangleMesh;
// `scene`, if given, is a TriangleScene built on scan (the border's walks cast rays on it).
class TriangleScene;
FitReport fit_feature_model(const FitSettings& s, const TriangleMesh& scan, const SurfaceQuery& surface,
                            const TriangleScene* scene = nullptr);

}  // namespace dermis
