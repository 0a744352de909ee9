// Mesh soundness counts and size figures.
#include "kernels/mesh_stats.hpp"

#include <algorithm>
#include <cmath>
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

std::size_t count_folds(Span<const float> xyz, Span<const VertexIndex> triangles, double degrees) {
  const std::size_t nt = triangles.size() / 3;
  const double cos_limit = degrees == 90 ? 0.0 : std::cos(degrees * M_PI / 180.0);
  std::vector<double> n(3 * nt);
  for (std::size_t f = 0; f < nt; ++f) {
    const float* a = &xyz[3 * triangles[3 * f]];
    const float* b = &xyz[3 * triangles[3 * f + 1]];
    const float* c = &xyz[3 * triangles[3 * f + 2]];
    const double u[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
    const double v[3] = {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]};
    n[3 * f] = u[1] * v[2] - u[2] * v[1];
    n[3 * f + 1] = u[2] * v[0] - u[0] * v[2];
    n[3 * f + 2] = u[0] * v[1] - u[1] * v[0];
  }
  // Directed edges (from, to, face), sorted so that an edge meets its twin (to, from).
  struct E {
    VertexIndex a, b;
    std::uint32_t f;
  };
  std::vector<E> e;
  e.reserve(3 * nt);
  for (std::size_t f = 0; f < nt; ++f)
    for (int k = 0; k < 3; ++k) {
      const VertexIndex a = triangles[3 * f + k], b = triangles[3 * f + (k + 1) % 3];
      if (a < b) e.push_back({a, b, static_cast<std::uint32_t>(f)});
    }
  std::sort(e.begin(), e.end(), [](const E& x, const E& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });
  std::size_t folds = 0;
  for (std::size_t f = 0; f < nt; ++f)
    for (int k = 0; k < 3; ++k) {
      const VertexIndex a = triangles[3 * f + k], b = triangles[3 * f + (k + 1) % 3];
      if (a < b) continue;  // the twin (b, a) with b < a
      auto it = std::lower_bound(e.begin(), e.end(), E{b, a, 0}, [](const E& x, const E& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });
      for (; it != e.end() && it->a == b && it->b == a; ++it) {
        const double* p = &n[3 * f];
        const double* q = &n[3 * it->f];
        const double pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2], qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
        if (pp > 0 && qq > 0 && p[0] * q[0] + p[1] * q[1] + p[2] * q[2] < cos_limit * std::sqrt(pp * qq)) ++folds;
      }
    }
  return folds;
}

}  // namespace dermis
