// `dermis capture`: a scan's control and 3D skin in one folder, the scan read once: simplified
// into a control (engine/mesh/simplify.hpp), then captured on it (engine/skin/parameterize.hpp)
// from memory. OUT/control.ply, OUT/scan.skin and OUT/summary.json appear together or not at all
// (formats/atomic_file.hpp StagingFolder): the unit of work of `dermis batch capture`.
#pragma once

#include <functional>
#include <string>

#include "engine/mesh/simplify.hpp"
#include "engine/skin/parameterize.hpp"

namespace dermis {

struct CaptureSettings {
  std::string scan_name;               // names the scan in errors and the summary
  const TriangleMesh* scan = nullptr;  // validated
  std::string out_dir;
  double fraction = 0.02;              // the control's triangles, as a fraction of the scan's ...
  std::size_t triangles = 0;           // ... or as a count (wins when non-zero)
  SimplifySettings simplify;           // target_triangles is set from the two above
  ParameterizeSettings parameterize;   // paths and meshes are set here; the rest is the caller's
};

struct CaptureReport {
  SimplifyReport simplify;
  ParameterizeReport parameterize;
  std::size_t target_triangles = 0;
  double seconds_simplify = 0, seconds_total = 0;
  std::string control_path, skin_path, summary_path;  // where they are once committed
};

// Builds the folder; `summary` gives the bytes of OUT/summary.json from the report (written last,
// before the folder is committed). Throws SettingsError (a target below one triangle),
// InputError, WriteError, Interrupted.
CaptureReport capture(const CaptureSettings& s, const std::function<std::string(const CaptureReport&)>& summary);

}  // namespace dermis
