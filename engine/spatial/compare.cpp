// Metro distances between meshes, both ways.
#include "engine/spatial/compare.hpp"


#include <cmath>

#include "engine/parallel.hpp"
#include "engine/spatial/surface_query.hpp"
#include "engine/timing.hpp"

namespace dermis {

namespace {
DistanceStats one_way(const TriangleMesh& from, const SurfaceQuery& to) {
  // Vertices in Morton order, so that each one's search is bounded by its predecessor's closest
  // point (neighbouring vertices have neighbouring closest points): the distances are the same
  // in any order, the searches far shorter.
  // Only the vertices of the surface: one in no triangle is not a point of the mesh (Metro
  // samples the surface), so a mesh is at distance zero from itself whatever it holds.
  const std::size_t n = from.vertex_count();
  std::vector<char> used(n, 0);
  for (VertexIndex v : from.triangles) used[v] = 1;
  std::vector<std::uint32_t> every;
  every.reserve(n);
  for (std::size_t i = 0; i < n; ++i)
    if (used[i]) every.push_back(static_cast<std::uint32_t>(i));
  std::vector<std::uint32_t> idx = morton_order(from.xyz.data(), every);  // positions into every
  for (std::uint32_t& k : idx) k = every[k];                                  // now vertices
  // Distances in parallel, summed in vertex order: the figures are the same bits on every run.
  Buffer<double> d(n);
  parallel_for(idx.size(), 1024, [&](const IndexRange& r) {
    Vec3 last;
    bool have = false;
    for (std::size_t k = r.begin(); k < r.end(); ++k) {
      const Vec3 p = load3(from.xyz.data(), idx[k]);
      d[idx[k]] = to.distance_within(p, have ? norm(p - last) : std::numeric_limits<double>::infinity(), &last);
      have = true;
    }
  });
  DistanceStats all;
  for (std::size_t i = 0; i < n; ++i)
    if (used[i]) all.add(d[i]);
  return all;
}
}  // namespace

CompareReport compare_meshes(const TriangleMesh& a, const TriangleMesh& b) {
  const SurfaceQuery qb(b);
  return compare_meshes(a, b, qb);
}

CompareReport compare_meshes(const TriangleMesh& a, const TriangleMesh& b, const SurfaceQuery& qb) {
  const SurfaceQuery qa(a);
  return compare_meshes(a, b, qa, qb);
}

CompareReport compare_meshes(const TriangleMesh& a, const TriangleMesh& b, const SurfaceQuery& qa, const SurfaceQuery& qb) {
  const auto t0 = Clock::now();
  CompareReport r;
  r.a_vertices = a.vertex_count();
  r.a_triangles = a.triangle_count();
  r.b_vertices = b.vertex_count();
  r.b_triangles = b.triangle_count();
  r.diagonal = bounding_box(b.xyz).diagonal();
  r.a_to_b = one_way(a, qb);
  r.b_to_a = one_way(b, qa);
  r.seconds = since(t0);
  return r;
}

}  // namespace dermis
