// Closest points on a triangle mesh through Embree point queries (exact point-to-triangle
// distances), one at a time or many in parallel; the query that compare, fit, refine, landmarks
// and the nearest fallback share.
#pragma once

#include <memory>
#include <vector>

#include "kernels/loop_subdivision.hpp"

namespace dermis {

class TriangleScene;  // engine/spatial/triangle_scene.hpp

// An Embree scene over a triangle mesh for closest-point queries. Thread-safe queries.
class SurfaceQuery {
 public:
  explicit SurfaceQuery(const TriangleMesh& mesh);  // the mesh must outlive the query
  // Over a scene already built on `mesh` (both must outlive the query).
  SurfaceQuery(const TriangleMesh& mesh, const TriangleScene& scene);
  ~SurfaceQuery();
  SurfaceQuery(const SurfaceQuery&) = delete;
  SurfaceQuery& operator=(const SurfaceQuery&) = delete;
  // Distance from p to the closest point of the surface; `triangle` receives its triangle.
  double distance(const Vec3& p, TriangleIndex* triangle = nullptr) const;
  // The same, given a bound: the surface has a point within `bound` of p (infinity: none known);
  // a tight bound saves most of the search. `closest` receives the closest point.
  double distance_within(const Vec3& p, double bound, Vec3* closest, TriangleIndex* triangle = nullptr) const;
  // The nearest triangle of each point ids[k] (packed xyz) into out[k], in parallel: points are
  // taken in Morton order, each search bounded by the last one's closest point. Equally near
  // triangles resolve to the lowest index, so the result is distance()'s.
  void nearest_triangles(const float* xyz, const std::vector<std::uint32_t>& ids, TriangleIndex* out) const;
  // Distances of n points (packed xyz) in parallel.
  void distances(const float* xyz, std::size_t n, double* out) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Positions k into ids, in Morton order of the points ids[k] (packed xyz; ties by k): the order
// in which bounded searches from one point to the next stay short.
std::vector<std::uint32_t> morton_order(const float* xyz, const std::vector<std::uint32_t>& ids);

}  // namespace dermis
