#include "kernels/loop_subdivision.hpp"

#include <algorithm>
#include <numeric>

namespace dermis {

EdgeTable build_edge_table(Span<const VertexIndex> triangles) {
  // Corners bucketed by their edge's smaller end (a counting sort, linear), then each bucket
  // sorted by (larger end, corner): the (min, max) order of a full sort, at a fraction of its cost.
  const std::size_t corners = triangles.size() - triangles.size() % 3;
  VertexIndex nv = 0;
  for (std::size_t i = 0; i < corners; ++i) nv = std::max(nv, static_cast<VertexIndex>(triangles[i] + 1));
  const auto ends = [&](std::size_t c) {
    const std::size_t t = c - c % 3;
    const VertexIndex a = triangles[c], b = triangles[t + (c - t + 1) % 3];
    return a < b ? std::make_pair(a, b) : std::make_pair(b, a);
  };
  std::vector<std::uint32_t> start(std::size_t(nv) + 1, 0);
  for (std::size_t c = 0; c < corners; ++c) ++start[ends(c).first + 1];
  for (std::size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
  std::vector<std::uint32_t> order(corners);
  {
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::size_t c = 0; c < corners; ++c) order[fill[ends(c).first]++] = static_cast<std::uint32_t>(c);
  }
  std::vector<VertexIndex> other(corners);
  for (std::size_t i = 0; i < corners; ++i) other[i] = ends(order[i]).second;
  for (std::size_t v = 0; v < nv; ++v) {
    // Insertion sort by the larger end; equal ends keep corner order (the bucket is filled in it).
    for (std::uint32_t i = start[v] + 1; i < start[v + 1]; ++i) {
      const VertexIndex key = other[i];
      const std::uint32_t c = order[i];
      std::uint32_t j = i;
      for (; j > start[v] && other[j - 1] > key; --j) {
        other[j] = other[j - 1];
        order[j] = order[j - 1];
      }
      other[j] = key;
      order[j] = c;
    }
  }
  EdgeTable e;
  e.of_corner.resize(corners);
  e.keys.reserve(corners / 2 + 16);
  e.faces.reserve(corners / 2 + 16);
  for (std::size_t v = 0; v < nv; ++v) {
    for (std::uint32_t i = start[v]; i < start[v + 1]; ++i) {
      const std::uint64_t k = std::uint64_t(v) << 32 | other[i];
      if (e.keys.empty() || e.keys.back() != k) {
        e.keys.push_back(k);
        e.faces.push_back(0);
      }
      e.faces.back() += 1;
      e.of_corner[order[i]] = static_cast<std::uint32_t>(e.keys.size() - 1);
    }
  }
  return e;
}

TriangleMesh loop_subdivide(const TriangleMesh& mesh) {
  const std::size_t nv = mesh.vertex_count(), nt = mesh.triangle_count();
  const EdgeTable edges = build_edge_table(mesh.triangles);
  const std::size_t ne = edges.keys.size();
  const float* X = mesh.xyz.data();

  TriangleMesh out;
  out.xyz.resize(3 * (nv + ne));

  // Edge points: accumulate the opposite vertices of each interior edge.
  std::vector<Vec3> opposite(ne);
  for (std::size_t t = 0; t < nt; ++t) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t e = edges.of_corner[3 * t + k];
      if (edges.faces[e] == 2) opposite[e] += load3(X, mesh.triangles[3 * t + (k + 2) % 3]);
    }
  }
  // Vertex rules: neighbour sums over all edges, boundary-neighbour sums over crease edges.
  std::vector<Vec3> ring(nv), crease_ring(nv);
  std::vector<std::uint32_t> valence(nv, 0), crease_count(nv, 0);
  for (std::size_t e = 0; e < ne; ++e) {
    const VertexIndex a = static_cast<VertexIndex>(edges.keys[e] >> 32);
    const VertexIndex b = static_cast<VertexIndex>(edges.keys[e] & 0xffffffffu);
    const Vec3 pa = load3(X, a), pb = load3(X, b);
    ring[a] += pb; ring[b] += pa;
    ++valence[a]; ++valence[b];
    if (edges.faces[e] != 2) {
      crease_ring[a] += pb; crease_ring[b] += pa;
      ++crease_count[a]; ++crease_count[b];
      store3(out.xyz.data() + 3 * (nv + e), (pa + pb) * 0.5);
    } else {
      store3(out.xyz.data() + 3 * (nv + e), (pa + pb) * 0.375 + opposite[e] * 0.125);
    }
  }
  for (std::size_t i = 0; i < nv; ++i) {
    const Vec3 p = load3(X, i);
    Vec3 q = p;
    if (crease_count[i] == 0 && valence[i] > 0) {
      const double n = valence[i];
      const double c = 0.375 + 0.25 * std::cos(2.0 * M_PI / n);
      const double beta = (0.625 - c * c) / n;
      q = p * (1.0 - n * beta) + ring[i] * beta;
    } else if (crease_count[i] == 2) {
      q = p * 0.75 + crease_ring[i] * 0.125;
    }
    store3(out.xyz.data() + 3 * i, q);
  }
  out.triangles.resize(12 * nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const VertexIndex a = mesh.triangles[3 * t], b = mesh.triangles[3 * t + 1], c = mesh.triangles[3 * t + 2];
    const VertexIndex ab = static_cast<VertexIndex>(nv + edges.of_corner[3 * t]);
    const VertexIndex bc = static_cast<VertexIndex>(nv + edges.of_corner[3 * t + 1]);
    const VertexIndex ca = static_cast<VertexIndex>(nv + edges.of_corner[3 * t + 2]);
    const VertexIndex quad[12] = {a, ab, ca, ab, b, bc, ca, bc, c, ab, bc, ca};
    std::copy(quad, quad + 12, out.triangles.begin() + 12 * t);
  }
  return out;
}

TriangleMesh loop_subdivide(const TriangleMesh& mesh, int levels) {
  TriangleMesh m = mesh;
  for (int i = 0; i < levels; ++i) m = loop_subdivide(m);
  return m;
}

}  // namespace dermis
