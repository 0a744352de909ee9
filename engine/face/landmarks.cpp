// Feature points by similarity ICP of the generic model onto a scan.
#include "engine/spatial/surface_query.hpp"

#include "engine/parallel.hpp"
#include "engine/face/landmarks.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>

#include "engine/spatial/compare.hpp"
#include "engine/skin/control.hpp"
#include "engine/timing.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "kernels/metrics.hpp"

namespace dermis {

AlignReport derive_landmarks(const AlignSettings& s) {
  const auto t0 = Clock::now();
  TriangleMesh scan_read;
  if (!s.scan_mesh) scan_read = read_valid_mesh(s.scan_path);
  const TriangleMesh& scan = s.scan_mesh ? *s.scan_mesh : scan_read;
  const TriangleMesh generic = read_valid_mesh(s.generic_path);
  if (scan.triangle_count() == 0) throw InputError(s.scan_path, "", "scan has no triangles");
  if (generic.vertex_count() < 4) throw InputError(s.generic_path, "", "generic model has fewer than 4 vertices");
  const std::vector<FeaturePoint> features = read_features(s.features_path, generic.vertex_count());
  const Vec3 up = normalized(s.up), fwd0 = s.forward - up * dot(s.forward, up);
  if (norm(fwd0) < 1e-9) throw InputError(s.scan_path, "", "--up and --forward must not be parallel");
  const Vec3 fwd = normalized(fwd0), lat = cross(up, fwd);

  // Initial similarity: the forward-most vertices coincide, lateral extents match.
  const auto frame = [&](const TriangleMesh& m, Vec3* tip, double* width) {
    double best = -std::numeric_limits<double>::infinity(), lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (std::size_t i = 0; i < m.vertex_count(); ++i) {
      const Vec3 p = load3(m.xyz.data(), i);
      if (dot(p, fwd) > best) {
        best = dot(p, fwd);
        *tip = p;
      }
      lo = std::min(lo, dot(p, lat));
      hi = std::max(hi, dot(p, lat));
    }
    *width = std::max(hi - lo, 1e-30);
  };
  Vec3 tip_g, tip_s;
  double width_g, width_s;
  frame(generic, &tip_g, &width_g);
  frame(scan, &tip_s, &width_s);
  const double s0 = width_s / width_g;
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() *= s0;
  T.block<3, 1>(0, 3) = Eigen::Vector3d(tip_s.x, tip_s.y, tip_s.z) - s0 * Eigen::Vector3d(tip_g.x, tip_g.y, tip_g.z);

  const SurfaceQuery query(scan);
  const double diag = bounding_box(scan.xyz).diagonal();
  const std::size_t n = generic.vertex_count();
  const auto apply = [&](const Eigen::Matrix4d& M, const Vec3& p) {
    const Eigen::Vector4d q = M * Eigen::Vector4d(p.x, p.y, p.z, 1.0);
    return Vec3{q.x(), q.y(), q.z()};
  };
  const auto closest = [&](const Vec3& p) {
    TriangleIndex t = kNoTriangle;
    query.distance(p, &t);
    const VertexIndex* f = scan.triangles.data() + 3 * std::size_t(t);
    return closest_point_on_triangle(p, load3(scan.xyz.data(), f[0]), load3(scan.xyz.data(), f[1]), load3(scan.xyz.data(), f[2]));
  };
  AlignReport rep;
  std::vector<Vec3> target(n);
  std::vector<double> dist(n);
  for (rep.iterations = 1; rep.iterations <= s.max_iterations; ++rep.iterations) {
    parallel_for(n, 256, [&](const IndexRange& r) {
      for (std::size_t i = r.begin(); i < r.end(); ++i) {
        const Vec3 p = apply(T, load3(generic.xyz.data(), i));
        target[i] = closest(p);
        dist[i] = norm(target[i] - p);
      }
    });
    std::vector<double> sorted = dist;
    std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
    const double cut = s.trim * sorted[n / 2] + 1e-12 * diag;
    std::vector<std::size_t> kept;
    for (std::size_t i = 0; i < n; ++i)
      if (dist[i] <= cut) kept.push_back(i);
    if (kept.size() < 4) throw InputError(s.scan_path, "", "the generic model does not align to this scan (fewer than 4 pairs kept)");
    Eigen::Matrix3Xd src(3, kept.size()), dst(3, kept.size());
    double ss = 0;
    for (std::size_t k = 0; k < kept.size(); ++k) {
      const Vec3 g = load3(generic.xyz.data(), kept[k]);
      src.col(k) << g.x, g.y, g.z;
      dst.col(k) << target[kept[k]].x, target[kept[k]].y, target[kept[k]].z;
      ss += dist[kept[k]] * dist[kept[k]];
    }
    rep.rms = std::sqrt(ss / double(kept.size())) / diag;
    rep.kept_fraction = double(kept.size()) / double(n);
    const Eigen::Matrix4d next = Eigen::umeyama(src, dst, true);
    const double change = (next - T).cwiseAbs().maxCoeff();
    T = next;
    rep.last_change = change;
    if (change < 1e-7 * std::max(1.0, T.block<3, 1>(0, 3).cwiseAbs().maxCoeff())) {
      rep.converged = true;
      break;
    }
  }
  rep.iterations = std::min(rep.iterations, s.max_iterations);
  rep.scale = std::cbrt(T.topLeftCorner<3, 3>().determinant());
  for (const FeaturePoint& f : features) rep.points.push_back({f.name, closest(apply(T, load3(generic.xyz.data(), f.vertex)))});
  if (!s.output_path.empty()) write_landmarks(s.output_path, rep.points);
  rep.seconds = since(t0);
  return rep;
}

}  // namespace dermis
