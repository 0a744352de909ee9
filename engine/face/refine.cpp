// Shape refinement: cylindrical (and nose-axis) projection of a preliminary model onto the scan.
#include "engine/face/refine.hpp"


#include <chrono>
#include <map>

#include "engine/parallel.hpp"
#include "engine/skin/control.hpp"
#include "engine/spatial/triangle_scene.hpp"
#include "engine/timing.hpp"
#include "formats/error.hpp"
#include "formats/landmarks.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "kernels/normals.hpp"

namespace dermis {

namespace {
// Distance along +dir and -dir from o to the scan (the nearer), or +inf.
double nearest_hit(RTCScene scene, const Vec3& o, const Vec3& dir, double tfar, Vec3* hit) {
  double best = std::numeric_limits<double>::infinity();
  for (double sign : {1.0, -1.0}) {
    const RTCRayHit rh = intersect(scene, o, dir * sign, float(tfar));
    if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID && rh.ray.tfar < best) {
      best = rh.ray.tfar;
      *hit = o + dir * (sign * best);
    }
  }
  return best;
}
// Vertices whose ray missed the scan or went past the threshold, and vertices of triangles the
// projection turned over (a refined triangle facing against its preliminary self: rays of
// neighbouring vertices that crossed, at a nostril, a lip, an ear, the face's silhouette),
// follow their neighbours instead: their displacements from the preliminary model become the
// harmonic extension of the others' (each the mean of its neighbours', Gauss-Seidel sweeps).
// Repeated while the extension leaves triangles turned over, up to `rounds` times. Returns the
// number of vertices so placed; `turned` counts those freed for a turned triangle.
std::size_t follow_neighbours(const TriangleMesh& pre, std::vector<unsigned char>& state, TriangleMesh* out, double tolerance,
                              int rounds, std::size_t* turned, std::size_t* sweeps_total) {
  const std::size_t nv = pre.vertex_count(), nt = pre.triangle_count();
  const auto& t = pre.triangles;
  // Vertex adjacency (CSR, with repeats: each triangle adds its two other corners).
  std::vector<std::uint32_t> start(nv + 1, 0);
  for (VertexIndex v : t) start[v + 1] += 2;
  for (std::size_t i = 0; i < nv; ++i) start[i + 1] += start[i];
  std::vector<std::uint32_t> nbr(start.back()), fill(start.begin(), start.end() - 1);
  for (std::size_t f = 0; f < nt; ++f)
    for (int c = 0; c < 3; ++c) {
      const VertexIndex v = t[3 * f + c];
      nbr[fill[v]++] = t[3 * f + (c + 1) % 3];
      nbr[fill[v]++] = t[3 * f + (c + 2) % 3];
    }
  const auto normal = [&](const auto& xyz, std::size_t f) {
    const Vec3 a = load3(xyz.data(), t[3 * f]), b = load3(xyz.data(), t[3 * f + 1]), c = load3(xyz.data(), t[3 * f + 2]);
    return cross(b - a, c - a);
  };
  std::vector<double> disp(3 * nv, 0.0);
  for (std::size_t i = 0; i < nv; ++i)
    for (int c = 0; c < 3; ++c) disp[3 * i + c] = double(out->xyz[3 * i + c]) - double(pre.xyz[3 * i + c]);
  *turned = 0;
  *sweeps_total = 0;
  std::size_t freed = 0;
  for (int round = 0; round <= rounds; ++round) {
    if (round > 0) {
      // Triangles turned over by the moves so far: their corners follow too.
      std::size_t added = 0;
      for (std::size_t f = 0; f < nt; ++f) {
        if (dot(normal(out->xyz, f), normal(pre.xyz, f)) >= 0) continue;
        for (int c = 0; c < 3; ++c) {
          const VertexIndex v = t[3 * f + c];
          if (state[v] == 0) {
            state[v] = 3;
            ++added;
          }
        }
      }
      *turned += added;
      if (added == 0) break;
    }
    std::vector<std::uint32_t> free_ids;
    for (std::size_t i = 0; i < nv; ++i)
      if (state[i] != 0) free_ids.push_back(static_cast<std::uint32_t>(i));
    freed = free_ids.size();
    if (free_ids.empty() || free_ids.size() == nv) break;
    for (std::size_t sweep = 0; sweep < 2000; ++sweep) {
      double change = 0;
      for (std::uint32_t v : free_ids) {
        const std::uint32_t n0 = start[v], n1 = start[v + 1];
        if (n0 == n1) continue;
        double m[3] = {0, 0, 0};
        for (std::uint32_t j = n0; j < n1; ++j)
          for (int c = 0; c < 3; ++c) m[c] += disp[3 * nbr[j] + c];
        const double inv = 1.0 / double(n1 - n0);
        for (int c = 0; c < 3; ++c) {
          const double x = m[c] * inv;
          change = std::max(change, std::fabs(x - disp[3 * v + c]));
          disp[3 * v + c] = x;
        }
      }
      ++*sweeps_total;
      if (change < tolerance) break;
    }
    for (std::uint32_t v : free_ids)
      for (int c = 0; c < 3; ++c) out->xyz[3 * v + c] = static_cast<float>(double(pre.xyz[3 * v + c]) + disp[3 * v + c]);
  }
  return freed;
}

}  // namespace

RefineReport refine_model(const RefineSettings& s) {
  const auto t0 = Clock::now();
  const TriangleMesh pre = read_valid_mesh(s.preliminary_path);
  const TriangleMesh scan = read_valid_mesh(s.scan_path);
  if (scan.triangle_count() == 0) throw InputError(s.scan_path, "", "scan has no triangles");
  const TriangleScene scene(scan);
  RefineReport rep = refine_model(s, pre, scan, scene);
  rep.seconds = since(t0);
  return rep;
}

RefineReport refine_model(const RefineSettings& s, const TriangleMesh& pre, const TriangleMesh& scan,
                          const TriangleScene& scene, TriangleMesh* refined) {
  const auto t0 = Clock::now();
  RefineReport rep;
  if (scan.triangle_count() == 0) throw InputError(s.scan_path, "", "scan has no triangles");
  const Vec3 up = normalized(s.up), fwd0 = s.forward - up * dot(s.forward, up);
  if (norm(fwd0) < 1e-9) throw InputError(s.preliminary_path, "", "--up and --forward must not be parallel");
  const Vec3 fwd = normalized(fwd0), lat = cross(up, fwd);
  const Box3 box = bounding_box(pre.xyz);
  rep.center = s.center.value_or(Vec3{0.5 * (double(box.lo[0]) + box.hi[0]), 0.5 * (double(box.lo[1]) + box.hi[1]),
                                      0.5 * (double(box.lo[2]) + box.hi[2])});
  // Nose axis (eq. 3.6) and region, from the scan feature points.
  double nose_lat = 0, nose_fwd = 0, w = 0, up_lo = 0, up_hi = 0, a_lat = 0;
  if (!s.landmarks_path.empty()) {
    std::map<std::string, Vec3> m;
    for (const Landmark& l : read_landmarks(s.landmarks_path)) m[l.name] = l.position;
    for (const char* need : {"nose_bridge3", "nose_base0", "nose_base4"})
      if (!m.count(need)) throw InputError(s.landmarks_path, "", std::string("the nose axis needs '") + need + "'");
    const Vec3 A = m["nose_bridge3"], B = m["nose_base0"], C = m["nose_base4"];
    a_lat = dot(A, lat);
    nose_lat = a_lat;
    nose_fwd = 1.25 * std::min(dot(B, fwd), dot(C, fwd)) - 0.25 * dot(A, fwd);
    w = std::fabs(dot(B, lat) - dot(C, lat));
    up_lo = std::numeric_limits<double>::infinity();
    up_hi = -up_lo;
    for (const char* n : {"nose_bridge0", "nose_bridge1", "nose_bridge2", "nose_bridge3", "nose_base0", "nose_base1", "nose_base2",
                          "nose_base3", "nose_base4"})
      if (m.count(n)) {
        up_lo = std::min(up_lo, dot(m[n], up));
        up_hi = std::max(up_hi, dot(m[n], up));
      }
    up_lo -= 0.25 * w;
    up_hi += 0.25 * w;
    rep.nose_axis = true;
    rep.nose_point = lat * nose_lat + up * dot(A, up) + fwd * nose_fwd;
  }
  std::vector<float> normals;
  if (s.mode == ProjectionMode::kVertexNormal) {
    normals.resize(pre.xyz.size());
    vertex_normals(pre.xyz, pre.triangles, NormalWeighting::kEqual, normals, tbb_for);
  }
  const double limit = s.max_displacement * bounding_box(scan.xyz).diagonal();
  const std::size_t nv = pre.vertex_count();
  TriangleMesh out = pre;
  std::vector<unsigned char> state(nv, 0);  // 0 moved, 1 missed, 2 over threshold
  std::vector<unsigned char> in_nose(nv, 0);
  std::vector<double> moved_by(nv, 0);
  parallel_for(nv, 1024, [&](const IndexRange& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      const Vec3 v = load3(pre.xyz.data(), i);
      Vec3 dir;
      if (s.mode == ProjectionMode::kVertexNormal) {
        dir = load3(normals.data(), i);
      } else {
        Vec3 axis_point = rep.center;
        if (rep.nose_axis) {
          const double vl = dot(v, lat), vu = dot(v, up), vf = dot(v, fwd);
          if (std::fabs(vl - a_lat) <= 0.75 * w && vu >= up_lo && vu <= up_hi && vf > nose_fwd) {
            axis_point = rep.nose_point;
            in_nose[i] = 1;
          }
        }
        const Vec3 radial = v - axis_point;
        dir = normalized(radial - up * dot(radial, up));
      }
      if (dot(dir, dir) == 0) {
        state[i] = 1;
        continue;
      }
      Vec3 hit;
      const double t = nearest_hit(scene.get(), v, dir, limit * 4 + 1e-30, &hit);
      if (!std::isfinite(t)) {
        state[i] = 1;
      } else if (t > limit) {
        state[i] = 2;
      } else {
        store3(out.xyz.data() + 3 * i, hit);
        moved_by[i] = t;
      }
    }
  });
  std::vector<unsigned char> follow = state;
  if (s.follow) rep.followed = follow_neighbours(pre, follow, &out, limit * 1e-2, 8, &rep.turned, &rep.extension_sweeps);
  rep.vertices = nv;
  for (std::size_t i = 0; i < nv; ++i) {
    rep.moved += state[i] == 0;
    rep.missed += state[i] == 1;
    rep.over_threshold += state[i] == 2;
    rep.nose_region += in_nose[i];
    rep.max_move = std::max(rep.max_move, moved_by[i]);
  }
  write_mesh(s.output_path, out, std::string("dermis refine: ") +
                                           (s.mode == ProjectionMode::kCylindrical ? "cylindrical" : "vertex-normal") + " projection");
  if (refined) *refined = std::move(out);
  rep.seconds = since(t0);
  return rep;
}

}  // namespace dermis
