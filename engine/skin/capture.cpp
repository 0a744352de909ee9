#include "engine/skin/capture.hpp"

#include <filesystem>

#include "engine/timing.hpp"
#include "formats/atomic_file.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/text.hpp"

namespace dermis {

CaptureReport capture(const CaptureSettings& s, const std::function<std::string(const CaptureReport&)>& summary) {
  const auto t0 = Clock::now();
  const TriangleMesh& scan = *s.scan;
  if (scan.triangle_count() == 0) throw InputError(s.scan_name, "", "the scan has no triangles (a point set cannot be captured)");
  CaptureReport r;
  r.target_triangles = s.triangles ? s.triangles : static_cast<std::size_t>(s.fraction * double(scan.triangle_count()));
  if (!r.target_triangles)
    throw SettingsError("--fraction", format_number("%g", s.fraction) + " of " + std::to_string(scan.triangle_count()) +
                                          " triangles is less than one triangle");
  StagingFolder folder(s.out_dir);
  const auto t1 = Clock::now();
  SimplifySettings ss = s.simplify;
  ss.target_triangles = r.target_triangles;
  const TriangleMesh control = simplify_mesh(scan, ss, &r.simplify);
  r.seconds_simplify = since(t1);
  if (control.triangle_count() == 0)
    throw InputError(s.scan_name, "", "simplified to a control without triangles (" + std::to_string(scan.triangle_count()) +
                                          " triangles, a target of " + std::to_string(r.target_triangles) + "): give a larger --fraction or --triangles");
  write_mesh(folder.path("control.ply"), control, "dermis capture: control");

  ParameterizeSettings ps = s.parameterize;
  ps.scan_path = s.scan_name;
  ps.scan_mesh = &scan;
  ps.control_path = folder.path("control.ply");
  ps.control_mesh = &control;
  ps.output_path = folder.path("scan.skin");
  r.parameterize = parameterize(ps);
  const std::filesystem::path out = std::filesystem::path(s.out_dir).lexically_normal();
  r.control_path = (out / "control.ply").string();
  r.skin_path = (out / "scan.skin").string();
  r.summary_path = (out / "summary.json").string();
  r.seconds_total = since(t0);
  write_file_atomic(folder.path("summary.json"), summary(r));
  folder.commit();
  return r;
}

}  // namespace dermis
