// Metro-style distances between two meshes (Cignoni et al. 1998): from every vertex of one mesh
// to the surface of the other (exact point-to-triangle distance through Embree point queries),
// in both directions, and the symmetric Hausdorff distance.
#pragma once

#include <memory>
#include <vector>

#include "kernels/loop_subdivision.hpp"
#include "kernels/metrics.hpp"

namespace dermis {

class TriangleScene;  // engine/embree_scene.hpp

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

struct CompareReport {
  std::size_t a_vertices = 0, a_triangles = 0, b_vertices = 0, b_triangles = 0;
  DistanceStats a_to_b, b_to_a;  // vertices of A to the surface of B, and back
  double diagonal = 0;           // bbox diagonal of B, the reference for relative figures
  double hausdorff() const { return std::max(a_to_b.max, b_to_a.max); }
  double seconds = 0;
};

CompareReport compare_meshes(const TriangleMesh& a, const TriangleMesh& b);
// The same with B's query given (one built once serves several comparisons with B).
CompareReport compare_meshes(const TriangleMesh& a, const TriangleMesh& b, const SurfaceQuery& b_query);
CompareReport compare_meshes(const TriangleMesh& a, const TriangleMesh& b, const SurfaceQuery& a_query, const SurfaceQuery& b_query);

}  // namespace dermis
