// `dermis hierarchy`: the multi-resolution representation of a scan (thesis chapter 3).
//
//   feature-based = fit(generic, features, scan landmarks)                      (3.2)
//   low    = refine(Loop^1(feature-based))                                      (Table 3.1)
//   medium = refine(Loop^2(low))
//   high   = refine(Loop^2(medium)), or refine(Loop^4(low)) with high_from_low
//   D_M-L = medium - Loop^2(low), D_H-M = high - Loop^2(medium), D_H-L = high - Loop^4(low)  (Table 3.2)
//   3D skins (Table 3.3): D_O-L on the preliminary medium (low, Loop x2), D_O-M on the preliminary
//   high (medium, Loop x2), D_O-H on high Loop x2.
// Every file goes to the output folder with a manifest.json naming each with its counts, the
// settings, a structure fingerprint per level (two people's levels match), the distances from
// each level to the scan, and the time of each step.
#pragma once

#include <cstddef>
#include <functional>
#include <string>

#include "engine/face/refine.hpp"
#include "kernels/rbf.hpp"

namespace dermis {

struct HierarchySettings {
  std::string scan_path, landmarks_path, generic_path, features_path, out_dir;
  // The scan in memory (validated; scan_path still names it), instead of reading scan_path.
  const TriangleMesh* scan_mesh = nullptr;
  std::string landmarks_name;  // what the manifest calls landmarks_path (empty: its absolute path)
  // No landmarks_path: the scan's feature points are derived from the generic model first
  // (engine/face/landmarks.hpp) and written to OUT/landmarks.csv.
  bool high_from_low = false;
  RbfMode rbf = RbfMode::kPositions;
  ProjectionMode projection = ProjectionMode::kCylindrical;
  Vec3 up{0, 1, 0}, forward{0, 0, 1};
  double max_displacement = 0.05;  // refinement threshold, relative to the scan's diagonal
  bool refine_follow = true;       // RefineSettings::follow
  bool skins = true;               // compute the three 3D skins
  // Rings of border extension (kernels/border.hpp) added to the feature-based model before
  // subdivision, each `border_width` boundary-edge lengths wide: a face-only generic model then
  // reaches past a scan's border (thesis 4.3.1). Deterministic in the face list, so every
  // person's levels keep one structure.
  int border_rings = 4;
  double border_width = 1.0;
  bool border_on_scan = true;  // FitSettings::border_on_scan; off: flat rings (--flat-border)
  // The 3D skins' search beyond e (engine/skin/mapping.hpp): retries with 2e and 4e, the nearest
  // fallback, then retries with 8e .. 256e for what it leaves, so that scan vertices deep in
  // cavities the face model spans (nostrils) are still captured. Measured on ict_face_identity003's
  // D_O-H: 91.1 % with 4 retries, 99.88 % with 8. On the bench face's D_O-H the fallback maps 83K
  // of the 90K vertices the 4e search leaves, so the six wide searches see only 7K (0.8 s).
  int skin_retries = 8;
  bool skin_fallback = true;
  int skin_fallback_after = 2;
  // For the program, which may fault in the heap ahead of the late peak in idle time
  // (engine/process/heap_warmer.hpp; the library starts no threads): told the bytes the 3D skin
  // on the high level will need once the feature-based model is known, then called right before
  // that step. Either may be empty.
  std::function<void(std::size_t bytes)> on_expected_peak;
  std::function<void()> on_peak;
};

struct HierarchyReport {
  std::string manifest_path;
  double seconds = 0;
  double low_rms = 0, medium_rms = 0, high_rms = 0;  // level vertices to the scan, relative to its diagonal
  double skin_coverage[3] = {0, 0, 0};               // D_O-L, D_O-M, D_O-H
};

HierarchyReport build_hierarchy(const HierarchySettings& s);

}  // namespace dermis
