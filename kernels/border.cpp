// Border extension of open meshes by rings of triangles.
#include "kernels/border.hpp"

#include <map>

#include "kernels/normals.hpp"

namespace dermis {

namespace {

TriangleMesh extend_once(const TriangleMesh& mesh, double width, BorderExtension* rep, std::vector<VertexIndex>* root) {
  const EdgeTable edges = build_edge_table(mesh.triangles);
  const std::size_t nv = mesh.vertex_count(), nt = mesh.triangle_count();
  const float* X = mesh.xyz.data();
  std::vector<Vec3> outward(nv);
  std::vector<double> length(nv, 0);
  std::vector<std::uint32_t> count(nv, 0);
  struct Directed { VertexIndex a, b; };
  std::vector<Directed> boundary;
  for (std::size_t t = 0; t < nt; ++t) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t e = edges.of_corner[3 * t + k];
      if (edges.faces[e] != 1) continue;
      const VertexIndex a = mesh.triangles[3 * t + k], b = mesh.triangles[3 * t + (k + 1) % 3];
      const VertexIndex c = mesh.triangles[3 * t + (k + 2) % 3];
      const Vec3 pa = load3(X, a), pb = load3(X, b), pc = load3(X, c);
      const Vec3 n = face_normal(pa, pb, pc);
      const Vec3 o = normalized(cross(pb - pa, n));
      if (dot(o, o) == 0) continue;  // degenerate face: no direction
      const double len = norm(pb - pa);
      for (VertexIndex v : {a, b}) {
        outward[v] += o;
        length[v] += len;
        ++count[v];
      }
      boundary.push_back({a, b});
    }
  }
  TriangleMesh out = mesh;
  std::vector<VertexIndex> moved(nv, kNoTriangle);
  for (std::size_t v = 0; v < nv; ++v) {
    if (!count[v]) continue;
    const Vec3 dir = normalized(outward[v]);
    if (dot(dir, dir) == 0) continue;
    const Vec3 p = load3(X, v) + dir * (width * length[v] / count[v]);
    moved[v] = static_cast<VertexIndex>(out.vertex_count());
    root->push_back((*root)[v]);
    out.xyz.insert(out.xyz.end(), {static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z)});
  }
  std::size_t added = 0;
  for (const Directed& e : boundary) {
    const VertexIndex a2 = moved[e.a], b2 = moved[e.b];
    if (a2 == kNoTriangle || b2 == kNoTriangle) continue;
    out.triangles.insert(out.triangles.end(), {e.b, e.a, a2, e.b, a2, b2});
    added += 2;
  }
  if (rep) {
    rep->boundary_edges += boundary.size();
    rep->added_vertices += out.vertex_count() - nv;
    rep->added_triangles += added;
  }
  return out;
}

}  // namespace

TriangleMesh extend_border(const TriangleMesh& mesh, double width, int rings, BorderExtension* report) {
  TriangleMesh m = mesh;
  const std::size_t nv = mesh.vertex_count();
  std::vector<VertexIndex> root(nv);  // per vertex so far: its spoke's root (itself for the input's)
  for (std::size_t v = 0; v < nv; ++v) root[v] = static_cast<VertexIndex>(v);
  std::vector<std::uint8_t> ring;
  for (int r = 0; r < rings; ++r) {
    m = extend_once(m, width, r == 0 ? report : nullptr, &root);
    ring.resize(m.vertex_count() - nv, static_cast<std::uint8_t>(r + 1));
  }
  if (report) {
    report->added_vertices = m.vertex_count() - nv;
    report->added_triangles = m.triangle_count() - mesh.triangle_count();
    report->root.assign(root.begin() + std::ptrdiff_t(nv), root.end());
    report->ring = std::move(ring);
  }
  return m;
}

}  // namespace dermis
