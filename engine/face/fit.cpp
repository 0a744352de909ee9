// The feature-based model: RBF networks on the generic model's feature vertices.
#include "engine/face/fit.hpp"

#include <Eigen/Geometry>

#include <chrono>
#include <map>

#include "engine/spatial/surface_query.hpp"
#include "engine/spatial/compare.hpp"
#include "engine/spatial/triangle_scene.hpp"
#include "engine/skin/control.hpp"
#include "engine/timing.hpp"
#include "kernels/border.hpp"
#include "kernels/normals.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <limits>
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"

namespace dermis {

namespace {

// The border rings laid on the scan (FitSettings::border_on_scan). Each spoke of the rings (a
// boundary vertex of the fitted model, its root, and the ring vertices grown from it,
// kernels/border.hpp) points half way between its flat direction and the direction away from the
// fitted face's centroid (so the spokes of a concave stretch, under the chin, spread instead of
// meeting). It is walked on the scan from its root in steps of an eighth of a ring and ends where
// the scan does; its ring vertices are then spread evenly along the walk and `past` ring widths
// beyond it, straight on (the refinement puts what lies past the scan's border on its closest
// point, so the level reaches the scan's border everywhere). A spoke is at least `min_share` of
// its flat length (the scan ends at the model's border: no ring closes up) and its walk at most
// `max_stretch` times the mean flat length.
//   Spokes that do not point down walk as the refinement will see them (thesis 3.3.2): along
//   the straight line from the root to the flat tip in cylindrical coordinates (angle about a
//   vertical axis through the scan's box center, where the refinement's axis through the level's
//   box center comes to lie once the rings cover the scan; height along it), each point the scan hit by the
//   ray across the axis nearest to the walk's last point; rays that miss for up to a ring's width
//   are a hole, crossed. So the rings cover what the rays reach.
//   Spokes that point down (under the chin, where rays across a vertical axis graze the surface
//   and meet the neck first) walk on the surface: each step taken in the scan's tangent plane in
//   the spoke's direction and snapped to the closest scan point, straight on across a gap of up to
//   a ring where the scan resumes; such a walk ends where the scan does or where it would turn back.
struct Walk {
  std::vector<Vec3> points;
  std::vector<double> arc;  // arc length at each point
  void add(const Vec3& p) {
    arc.push_back(points.empty() ? 0.0 : arc.back() + norm(p - points.back()));
    points.push_back(p);
  }
};

Walk walk_on_surface(const SurfaceQuery& surface, const TriangleMesh& scan, const Vec3& from, const Vec3& outward, double length,
                     double step) {
  const auto snap = [&](const Vec3& p, Vec3* normal) {
    Vec3 c;
    TriangleIndex t = kNoTriangle;
    surface.distance_within(p, std::numeric_limits<double>::infinity(), &c, &t);
    if (t != kNoTriangle) {
      const VertexIndex* v = &scan.triangles[3 * std::size_t(t)];
      *normal = face_normal(load3(scan.xyz.data(), v[0]), load3(scan.xyz.data(), v[1]), load3(scan.xyz.data(), v[2]));
    }
    return c;
  };
  Walk w;
  Vec3 n;
  Vec3 p = snap(from, &n);
  if (norm(p - from) > 8 * step) {  // the scan is not near the root: the flat spoke
    w.add(from);
    return w;
  }
  w.add(p);
  while (w.arc.back() < length) {
    Vec3 d = normalized(outward - n * dot(outward, n));
    if (dot(d, d) == 0) d = outward;
    Vec3 c, nn;
    bool found = false;
    for (int j = 1; j <= 8 && !found; ++j) {
      const Vec3 q = p + d * (step * j);
      c = snap(q, &nn);
      found = dot(c - p, d) >= 0.5 * step * j && norm(c - q) <= 0.5 * step;
    }
    if (!found || dot(c - p, outward) <= 0) break;  // the scan's edge, or turned back
    n = nn;
    w.add(c);
    p = c;
  }
  return w;
}

struct Cylinder {
  Vec3 center, up, fwd, lat;
  double angle(const Vec3& p) const { return std::atan2(dot(p - center, lat), dot(p - center, fwd)); }
  double height(const Vec3& p) const { return dot(p - center, up); }
  Vec3 radial(double angle) const { return fwd * std::cos(angle) + lat * std::sin(angle); }
};

Walk walk_cylindrical(RTCScene rays, const Cylinder& cyl, const Vec3& from, const Vec3& tip, double stretch, double step_share,
                      double ring_width, double max_arc) {
  const double a0 = cyl.angle(from), h0 = cyl.height(from);
  double da = cyl.angle(tip) - a0;
  if (da > M_PI) da -= 2 * M_PI;
  if (da < -M_PI) da += 2 * M_PI;
  const double dh = cyl.height(tip) - h0;
  const Vec3 r0 = from - cyl.center - cyl.up * h0;
  double radius = norm(r0);
  Walk w;
  int misses = 0;
  for (double t = 0; t <= stretch + 1e-12; t += step_share) {
    const double a = a0 + t * da, h = h0 + t * dh;
    const Vec3 dir = cyl.radial(a);
    const Vec3 o = cyl.center + cyl.up * h + dir * radius;  // at the last point's distance from the axis
    double best = std::numeric_limits<double>::infinity();
    Vec3 hit;
    for (double sign : {1.0, -1.0}) {
      const RTCRayHit rh = intersect(rays, o, dir * sign, float(2 * ring_width));
      if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID && rh.ray.tfar < best) {
        best = rh.ray.tfar;
        hit = o + dir * (sign * best);
      }
    }
    // The scan ends where the rays miss for a ring's width (a shorter gap is a hole, crossed).
    if (!std::isfinite(best)) {
      if (++misses > 8) break;
      continue;
    }
    if (!w.points.empty() && norm(hit - w.points.back()) > ring_width * (1 + misses / 8.0)) break;  // onto another surface
    misses = 0;
    w.add(hit);
    if (w.arc.back() >= max_arc) break;
    radius = norm(hit - cyl.center - cyl.up * h);
  }
  return w;
}

Vec3 point_at(const Walk& w, const Vec3& outward, double s) {
  const std::size_t n = w.points.size();
  if (s >= w.arc.back()) {
    const Vec3 dir = n >= 2 ? normalized(w.points[n - 1] - w.points[n - 2]) : normalized(outward);
    return w.points.back() + dir * (s - w.arc.back());
  }
  std::size_t k = 1;
  while (w.arc[k] < s) ++k;
  const double f = (s - w.arc[k - 1]) / std::max(w.arc[k] - w.arc[k - 1], 1e-300);
  return w.points[k - 1] + (w.points[k] - w.points[k - 1]) * f;
}

struct RingsOnScan {
  std::size_t spokes = 0, by_rays = 0;
};

RingsOnScan lay_rings_on_scan(TriangleMesh& m, const TriangleMesh& fitted, const BorderExtension& ext, int rings,
                              const TriangleMesh& scan, const SurfaceQuery& surface, const TriangleScene& scene, const Vec3& up_axis,
                              const Vec3& forward, double min_share, double max_stretch, double past) {
  const std::size_t nv = fitted.vertex_count();
  // Each spoke's ring vertices in ring order.
  std::map<VertexIndex, std::vector<VertexIndex>> spokes;
  for (std::size_t k = 0; k < ext.root.size(); ++k) {
    auto& sp = spokes[ext.root[k]];
    if (sp.size() < std::size_t(ext.ring[k])) sp.resize(ext.ring[k], kNoTriangle);
    sp[ext.ring[k] - 1] = static_cast<VertexIndex>(nv + k);
  }
  Cylinder cyl;
  cyl.up = normalized(up_axis);
  cyl.fwd = normalized(forward - cyl.up * dot(forward, cyl.up));
  if (dot(cyl.up, cyl.up) == 0 || dot(cyl.fwd, cyl.fwd) == 0) return {};  // checked by the caller
  cyl.lat = cross(cyl.up, cyl.fwd);
  const Box3 box = bounding_box(scan.xyz);
  cyl.center = {0.5 * (double(box.lo[0]) + box.hi[0]), 0.5 * (double(box.lo[1]) + box.hi[1]), 0.5 * (double(box.lo[2]) + box.hi[2])};
  RingsOnScan rep;
  std::map<VertexIndex, Walk> walks;
  std::map<VertexIndex, double> length, flat_of;
  std::map<VertexIndex, Vec3> outward_of;
  double flat_sum = 0;
  for (const auto& [r, sp] : spokes) {
    if (std::size_t(rings) != sp.size() || std::find(sp.begin(), sp.end(), kNoTriangle) != sp.end()) continue;
    flat_of[r] = norm(load3(m.xyz.data(), sp.back()) - load3(m.xyz.data(), r));
    flat_sum += flat_of[r];
  }
  if (flat_of.empty()) return rep;
  Vec3 centroid;
  for (std::size_t v = 0; v < nv; ++v) centroid += load3(fitted.xyz.data(), v) * (1.0 / double(nv));
  const double flat_mean = flat_sum / double(flat_of.size());
  for (const auto& [r, flat] : flat_of) {
    const auto& sp = spokes[r];
    const Vec3 base = load3(m.xyz.data(), r);
    Vec3 outward = normalized(load3(m.xyz.data(), sp.front()) - base);
    {
      // Half way to the direction away from the fitted face's centroid: spokes of a concave
      // stretch of the border (under the chin) spread instead of meeting.
      const Vec3 blended = normalized(outward + normalized(base - centroid));
      if (dot(blended, outward) > 0) outward = blended;
    }
    const Vec3 tip = base + outward * flat;
    const double width = flat / rings;
    Walk w;
    if (dot(outward, cyl.up) > -0.7) {  // not pointing down (more than 45 degrees)
      w = walk_cylindrical(scene.get(), cyl, base, tip, max_stretch * flat_mean / flat, 1.0 / (8.0 * rings), width, max_stretch * flat_mean);
    }
    if (w.points.size() < 2) w = walk_on_surface(surface, scan, base, outward, max_stretch * flat_mean, width / 8.0);
    else ++rep.by_rays;
    length[r] = std::max(w.arc.back() + past * width, min_share * flat);
    walks[r] = std::move(w);
    outward_of[r] = outward;
  }
  for (const auto& [r, L] : length) {
    const auto& sp = spokes[r];
    for (int k = 1; k <= rings; ++k) store3(m.xyz.data() + 3 * std::size_t(sp[k - 1]), point_at(walks[r], outward_of[r], L * k / rings));
    ++rep.spokes;
  }
  return rep;
}

}  // namespace

FitReport fit_feature_model(const FitSettings& s) {
  const auto t0 = Clock::now();
  const TriangleMesh scan = read_valid_mesh(s.scan_path);
  if (scan.triangle_count() == 0) throw InputError(s.scan_path, "", "scan has no triangles");
  const TriangleScene scene(scan);
  const SurfaceQuery surface(scan, scene);
  FitReport rep = fit_feature_model(s, scan, surface, &scene);
  rep.seconds = since(t0);
  return rep;
}

FitReport fit_feature_model(const FitSettings& s, const TriangleMesh& scan, const SurfaceQuery& surface, const TriangleScene* scene) {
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
  if (s.border_rings > 0) {
    BorderExtension ext;
    TriangleMesh extended = extend_border(out, s.border_width, s.border_rings, &ext);
    if (s.border_on_scan) {
      const Vec3 up = normalized(s.up);
      if (dot(up, up) == 0 || norm(s.forward - up * dot(s.forward, up)) < 1e-9)
        throw InputError(s.scan_path, "", "--up must not be zero, nor parallel to --forward");
      std::unique_ptr<TriangleScene> own;
      if (!scene) own = std::make_unique<TriangleScene>(scan);
      const RingsOnScan ro = lay_rings_on_scan(extended, out, ext, s.border_rings, scan, surface, scene ? *scene : *own, s.up, s.forward, 0.15, 3.0, 0.5);
      rep.spokes_on_scan = ro.spokes;
      rep.spokes_by_rays = ro.by_rays;
    }
    out = std::move(extended);
  }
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
