// Metro-style distances between two meshes (Cignoni et al. 1998): from every vertex of one mesh
// to the surface of the other (exact point-to-triangle distance through Embree point queries),
// in both directions, and the symmetric Hausdorff distance. Vertices in no triangle are not
// points of the surface and are left out.
#pragma once

#include <algorithm>

#include "kernels/loop_subdivision.hpp"
#include "kernels/metrics.hpp"

namespace dermis {

class SurfaceQuery;  // engine/spatial/surface_query.hpp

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
