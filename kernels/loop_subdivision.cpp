#include "kernels/loop_subdivision.hpp"

#include <algorithm>
#include <numeric>

namespace dermis {

EdgeTable build_edge_table(Span<const VertexIndex> triangles, const ParallelFor& pf) {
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
  // Per bucket: the larger ends, insertion-sorted (equal ends keep corner order, the order the
  // bucket was filled in), and the number of distinct edges.
  std::vector<std::uint32_t> edge_start(std::size_t(nv) + 1, 0);
  pf(nv, 16384, [&](std::size_t v0, std::size_t v1) {
    for (std::size_t v = v0; v < v1; ++v) {
      for (std::uint32_t i = start[v]; i < start[v + 1]; ++i) other[i] = ends(order[i]).second;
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
      std::uint32_t distinct = 0;
      for (std::uint32_t i = start[v]; i < start[v + 1]; ++i) distinct += i == start[v] || other[i] != other[i - 1];
      edge_start[v + 1] = distinct;
    }
  });
  for (std::size_t v = 0; v < nv; ++v) edge_start[v + 1] += edge_start[v];
  const std::size_t ne = edge_start[nv];
  EdgeTable e;
  e.of_corner.resize(corners);
  e.keys.resize(ne);
  e.faces.assign(ne, 0);
  e.corners.assign(2 * ne, EdgeTable::kNoCorner);
  pf(nv, 16384, [&](std::size_t v0, std::size_t v1) {
    for (std::size_t v = v0; v < v1; ++v) {
      std::size_t k = std::size_t(edge_start[v]) - 1;
      for (std::uint32_t i = start[v]; i < start[v + 1]; ++i) {
        if (i == start[v] || other[i] != other[i - 1]) {
          e.keys[++k] = std::uint64_t(v) << 32 | other[i];
          e.corners[2 * k] = order[i];
        } else if (e.faces[k] == 1) {
          e.corners[2 * k + 1] = order[i];
        }
        e.faces[k] += 1;
        e.of_corner[order[i]] = static_cast<std::uint32_t>(k);
      }
    }
  });
  return e;
}

TriangleMesh loop_subdivide(const TriangleMesh& mesh, const ParallelFor& pf) {
  const std::size_t nv = mesh.vertex_count(), nt = mesh.triangle_count();
  const EdgeTable edges = build_edge_table(mesh.triangles, pf);
  const std::size_t ne = edges.keys.size();
  const float* X = mesh.xyz.data();
  const VertexIndex* T = mesh.triangles.data();

  TriangleMesh out;
  out.xyz.resize(3 * (nv + ne));

  // Edge points. An interior edge's opposite vertices are summed in corner order (its two
  // corners, ascending).
  pf(ne, 16384, [&](std::size_t b, std::size_t end) {
    for (std::size_t e = b; e < end; ++e) {
      const Vec3 pa = load3(X, static_cast<VertexIndex>(edges.keys[e] >> 32));
      const Vec3 pb = load3(X, static_cast<VertexIndex>(edges.keys[e] & 0xffffffffu));
      if (edges.faces[e] != 2) {
        store3(out.xyz.data() + 3 * (nv + e), (pa + pb) * 0.5);
        continue;
      }
      Vec3 opposite;
      for (int k = 0; k < 2; ++k) {
        const std::uint32_t c = edges.corners[2 * e + k];
        const std::size_t t = c / 3;
        opposite += load3(X, T[3 * t + (c - 3 * t + 2) % 3]);
      }
      store3(out.xyz.data() + 3 * (nv + e), (pa + pb) * 0.375 + opposite * 0.125);
    }
  });
  // Vertex rules: neighbour sums over all edges, boundary-neighbour sums over crease edges, in
  // edge order.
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
    }
  }
  pf(nv, 16384, [&](std::size_t b, std::size_t end) {
    for (std::size_t i = b; i < end; ++i) {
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
  });
  out.triangles.resize(12 * nt);
  pf(nt, 16384, [&](std::size_t b, std::size_t end) {
    for (std::size_t t = b; t < end; ++t) {
      const VertexIndex a = T[3 * t], bb = T[3 * t + 1], c = T[3 * t + 2];
      const VertexIndex ab = static_cast<VertexIndex>(nv + edges.of_corner[3 * t]);
      const VertexIndex bc = static_cast<VertexIndex>(nv + edges.of_corner[3 * t + 1]);
      const VertexIndex ca = static_cast<VertexIndex>(nv + edges.of_corner[3 * t + 2]);
      const VertexIndex quad[12] = {a, ab, ca, ab, bb, bc, ca, bc, c, ab, bc, ca};
      std::copy(quad, quad + 12, out.triangles.begin() + 12 * t);
    }
  });
  return out;
}

TriangleMesh loop_subdivide(const TriangleMesh& mesh, int levels, const ParallelFor& pf) {
  if (levels <= 0) return mesh;
  TriangleMesh m = loop_subdivide(mesh, pf);
  for (int i = 1; i < levels; ++i) m = loop_subdivide(m, pf);
  return m;
}

}  // namespace dermis
