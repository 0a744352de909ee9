// Mesh soundness counts and size figures.
#include "kernels/mesh_stats.hpp"

#include <algorithm>
#include <array>
#include <numeric>
#include <vector>

#include "kernels/loop_subdivision.hpp"

namespace dermis {

double mean_edge_length(Span<const float> xyz, Span<const VertexIndex> triangles) {
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t t = 0; t + 2 < triangles.size(); t += 3) {
    for (int k = 0; k < 3; ++k) {
      sum += norm(load3(xyz.data(), triangles[t + k]) - load3(xyz.data(), triangles[t + (k + 1) % 3]));
      ++n;
    }
  }
  return n ? sum / double(n) : 0;
}

MeshStats mesh_stats(Span<const float> xyz, Span<const VertexIndex> triangles) {
  MeshStats s;
  s.vertices = xyz.size() / 3;
  s.triangles = triangles.size() / 3;
  s.bbox_diagonal = bounding_box(xyz).diagonal();
  s.mean_edge_length = mean_edge_length(xyz, triangles);
  std::vector<char> used(s.vertices, 0);
  for (std::size_t t = 0; t + 2 < triangles.size(); t += 3) {
    const VertexIndex a = triangles[t], b = triangles[t + 1], c = triangles[t + 2];
    used[a] = used[b] = used[c] = 1;
    const Vec3 pa = load3(xyz.data(), a), pb = load3(xyz.data(), b), pc = load3(xyz.data(), c);
    const Vec3 cr = cross(pb - pa, pc - pa);
    if (a == b || b == c || a == c || dot(cr, cr) == 0) ++s.degenerate_triangles;
  }
  s.unreferenced_vertices = static_cast<std::size_t>(std::count(used.begin(), used.end(), 0));
  std::vector<std::uint32_t> order(s.vertices);
  std::iota(order.begin(), order.end(), 0u);
  const auto key = [&](std::uint32_t i) {
    return std::array<float, 3>{xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]};
  };
  std::sort(order.begin(), order.end(), [&](std::uint32_t x, std::uint32_t y) { return key(x) < key(y); });
  for (std::size_t i = 1; i < order.size(); ++i)
    if (key(order[i]) == key(order[i - 1])) ++s.duplicate_vertices;
  const EdgeTable e = build_edge_table(triangles);
  for (std::uint32_t f : e.faces) {
    if (f == 1) ++s.boundary_edges;
    if (f > 2) ++s.non_manifold_edges;
  }
  return s;
}

}  // namespace dermis
