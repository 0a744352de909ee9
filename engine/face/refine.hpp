// `dermis refine`: shape refinement (thesis 3.3.2). Each vertex of a preliminary model is moved
// to where its ray meets the scan, if the move is below a threshold; otherwise, or when the ray
// misses, it keeps its preliminary position (counted) in the thesis. By default
// (RefineSettings::follow) the level is kept on the scan and free of folds instead: see there.
//
// Rays. The model's frame is given by `up` (the thesis: +y) and `forward` (where the face looks,
// +z); lateral = up x forward. Cylindrical projection (the default): the ray through vertex v is
// perpendicular to the center axis (parallel to `up` through `center`), along the component of
// v - center orthogonal to `up`; it is cast both ways and the nearer hit taken. Nose region:
// vertices project about the nose projection axis instead, parallel to `up` through
//   ( A_lat, A_up, 1.25 min(B_fwd, C_fwd) - 0.25 A_fwd )                 (eq. 3.6 / 3.7)
// in (lateral, up, forward) coordinates, A the nose tip (nose_bridge3), B and C the alae
// (nose_base0, nose_base4). The nose region, explicitly: with w = |B_lat - C_lat|, the vertices
// with |v_lat - A_lat| <= 0.75 w, v_up within [min, max] of the nose feature points' up
// coordinates (nose_bridge0-3, nose_base0-4) widened by 0.25 w each way, and v_fwd greater than
// the nose axis's forward coordinate. Vertex-normal projection is the alternative mode.
#pragma once

#include <optional>
#include <string>

#include "kernels/types.hpp"

namespace dermis {

enum class ProjectionMode : std::uint8_t { kCylindrical = 0, kVertexNormal = 1 };

struct RefineSettings {
  std::string preliminary_path, scan_path, output_path;
  ProjectionMode mode = ProjectionMode::kCylindrical;
  std::optional<Vec3> center;         // a point of the center axis; default: the model's bbox center
  Vec3 up{0, 1, 0}, forward{0, 0, 1};
  std::string landmarks_path;         // scan feature points (for the nose axis); empty: no nose axis
  double max_displacement = 0.05;     // threshold, relative to the scan's bbox diagonal
  // The default, off the thesis's rule (--keep-missed turns all of this off):
  // - a ray that grazes the scan (under the chin) gives way to the closest scan point;
  // - vertices the rays miss in a region that reaches the model's border (past the scan's border)
  //   go to their closest scan point;
  // - the other missed vertices, those past the threshold, and the corners of triangles the
  //   projection turned over or folded follow their neighbours' displacements (a harmonic
  //   extension); those of them the scan lies right behind (within 45 degrees of the normal)
  //   then go to it, where that folds nothing;
  // - folds left are smoothed out (refine.cpp, untangle).
  bool follow = true;
};

struct RefineReport {
  // moved: vertices whose ray put them on the scan and that stay there; ray_hits_freed: those
  // whose ray hit but which follow their neighbours instead, as corners of triangles the
  // projection turned over or folded (they count in `turned` too). moved + ray_hits_freed +
  // missed + over_threshold = vertices.
  std::size_t vertices = 0, moved = 0, missed = 0, over_threshold = 0, nose_region = 0, ray_hits_freed = 0;
  bool nose_axis = false;
  Vec3 center, nose_point;
  double max_move = 0;
  std::size_t grazing = 0;           // rays that grazed the scan, replaced by the closest point
  std::size_t past_border = 0;       // missed vertices in regions reaching the border, put on the closest point
  std::size_t followed = 0;          // vertices placed by following their neighbours
  std::size_t turned = 0;            // of those, corners of triangles the projection turned over or folded
  std::size_t extension_sweeps = 0;  // Gauss-Seidel sweeps of the extension, all rounds
  std::size_t settled = 0;           // of the followed, those then put on the scan behind them
  std::size_t untangled = 0;         // vertices smoothed to take folds out
  std::size_t settled_after_untangling = 0;  // of those, put back toward the scan without folding a pair
  std::size_t folds_left = 0;        // folds (neighbours' normals > 90 degrees apart) left after that
  double seconds = 0;
};

RefineReport refine_model(const RefineSettings& s);

// The same on meshes already in memory (a pipeline refining several levels against one scan):
// `scan_scene` is built on `scan`, and the preliminary_path and scan_path are used only to name
// them in errors. The refined model is written to output_path and, when `refined` is given,
// also returned there.
class TriangleScene;
struct TriangleMesh;
RefineReport refine_model(const RefineSettings& s, const TriangleMesh& preliminary, const TriangleMesh& scan,
                          const TriangleScene& scan_scene, TriangleMesh* refined = nullptr);

}  // namespace dermis
