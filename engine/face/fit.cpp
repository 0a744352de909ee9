// The feature-based model: RBF networks on the generic model's feature vertices.
#include "engine/face/fit.hpp"

#include <Eigen/Geometry>

#include <chrono>
#include <map>

#include "engine/spatial/surface_query.hpp"
#include "engine/spatial/compare.hpp"
#include "engine/skin/control.hpp"
#include "engine/timing.hpp"
#include "kernels/border.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"

namespace dermis {

FitReport fit_feature_model(const FitSettings& s) {
  const auto t0 = Clock::now();
  const TriangleMesh scan = read_valid_mesh(s.scan_path);
  if (scan.triangle_count() == 0) throw InputError(s.scan_path, "", "scan has no triangles");
  const SurfaceQuery surface(scan);
  FitReport rep = fit_feature_model(s, scan, surface);
  rep.seconds = since(t0);
  return rep;
}

FitReport fit_feature_model(const FitSettings& s, const TriangleMesh& scan, const SurfaceQuery& surface) {
  const auto t0 = Clock::now();
  FitReport rep;
  const TriangleMesh generic = read_valid_mesh(s.generic_path);
  const std::vector<FeaturePoint> features = read_features(s.features_path, generic.vertex_count());
  if (scan.triangle_count() == 0) throw InputError(s.scan_path, "", "scan has no triangles");
  const std::vector<Landmark> marks = read_landmarks(s.landmarks_path);
  rep.generic_vertices = generic.vertex_count();
  rep.generic_triangles = generic.triangle_count();
  rep.scan_diagonal = bounding_box(scan.xyz).diagonal();

  std::map<std::string, Vec3> given;
  std::map<std::string, const FeaturePoint*> by_name;
  for (const FeaturePoint& f : features) by_name[f.name] = &f;
  for (const Landmark& l : marks) {
    if (by_name.count(l.name)) given[l.name] = l.position;
    else rep.unknown.push_back(l.name);
  }
  if (given.empty())
    throw InputError(s.landmarks_path, "", "none of its " + std::to_string(marks.size()) +
                                               " names is a feature point of the generic model (" + s.features_path + ")");
  if (given.size() < 4)
    throw InputError(s.landmarks_path, "", "only " + std::to_string(given.size()) +
                                               " usable feature points given (at least 4 are needed to fit and place the rest)");
  // Given points must lie on (near) the scan.
  for (const auto& [name, p] : given) {
    const double d = surface.distance(p);
    rep.max_landmark_distance = std::max(rep.max_landmark_distance, d);
    if (d > s.max_off_surface * rep.scan_diagonal)
      throw InputError(s.landmarks_path, "", "landmark '" + name + "' is " + std::to_string(d) + " from the scan surface (more than " +
                                                 std::to_string(s.max_off_surface) + " of its diagonal " +
                                                 std::to_string(rep.scan_diagonal) + ")");
  }
  // Similarity from generic feature vertices to the given points, fitted on the majors.
  std::vector<const FeaturePoint*> basis;
  for (const FeaturePoint& f : features)
    if (f.major && given.count(f.name)) basis.push_back(&f);
  if (basis.size() < 3) {
    basis.clear();
    for (const FeaturePoint& f : features)
      if (given.count(f.name)) basis.push_back(&f);
  }
  Eigen::Matrix4d similarity = Eigen::Matrix4d::Identity();
  const bool can_place = basis.size() >= 3;
  if (can_place) {
    Eigen::Matrix3Xd src(3, basis.size()), dst(3, basis.size());
    for (std::size_t i = 0; i < basis.size(); ++i) {
      const Vec3 g = load3(generic.xyz.data(), basis[i]->vertex), t = given[basis[i]->name];
      src.col(Eigen::Index(i)) << g.x, g.y, g.z;
      dst.col(Eigen::Index(i)) << t.x, t.y, t.z;
    }
    similarity = Eigen::umeyama(src, dst, true);
  }
  std::vector<Vec3> centers, targets;
  for (const FeaturePoint& f : features) {
    const Vec3 g = load3(generic.xyz.data(), f.vertex);
    Vec3 target;
    if (given.count(f.name)) {
      target = given[f.name];
      rep.given.push_back(f.name);
    } else if (!f.major && can_place) {
      const Eigen::Vector4d q = similarity * Eigen::Vector4d(g.x, g.y, g.z, 1.0);
      const Vec3 guess{q.x(), q.y(), q.z()};
      TriangleIndex tri = kNoTriangle;
      surface.distance(guess, &tri);
      const VertexIndex* v = &scan.triangles[3 * std::size_t(tri)];
      target = closest_point_on_triangle(guess, load3(scan.xyz.data(), v[0]), load3(scan.xyz.data(), v[1]), load3(scan.xyz.data(), v[2]));
      rep.placed.push_back(f.name);
    } else {
      if (f.major) rep.skipped_major.push_back(f.name);
      continue;
    }
    centers.push_back(g);
    targets.push_back(target);
    rep.targets.push_back({f.name, target});
  }
  RbfNetwork net;
  if (!net.train(centers, s.mode))
    throw InputError(s.features_path, "", "feature vertices coincide or make the RBF system singular");
  net.set_targets(targets);
  rep.center_residual = net.center_residual();
  TriangleMesh out = generic;
  net.evaluate(generic.xyz, out.xyz);
  if (s.border_rings > 0) out = extend_border(out, s.border_width, s.border_rings);
  write_mesh(s.output_path, out,
             "dermis fit: feature-based model (RBF, Hardy multiquadric)" +
                 (s.border_rings > 0 ? ", border extended by " + std::to_string(s.border_rings) + " rings" : std::string()));
  if (!s.placed_path.empty()) write_landmarks(s.placed_path, rep.targets);
  // Every feature point as it lies on the model: the given and placed ones exactly (the RBF
  // interpolates them), the majors the scan lacks where the RBF carried them; the border rings
  // keep the generic vertices' indices.
  if (!s.on_model_path.empty()) {
    std::vector<Landmark> on_model;
    for (const FeaturePoint& p : read_features(s.features_path, generic.vertex_count()))
      on_model.push_back({p.name, load3(out.xyz.data(), p.vertex)});
    write_landmarks(s.on_model_path, on_model);
  }
  rep.model = std::move(out);
  rep.seconds = since(t0);
  return rep;
}

}  // namespace dermis
