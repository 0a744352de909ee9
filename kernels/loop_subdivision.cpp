// Loop subdivision with crease rules and the derived edge tables.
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
  Buffer<std::uint32_t> order(corners);
  {
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::size_t c = 0; c < corners; ++c) order[fill[ends(c).first]++] = static_cast<std::uint32_t>(c);
  }
  Buffer<VertexIndex> other(corners);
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

bool subdivided_edge_table(const TriangleMesh& mesh, const EdgeTable& edges, EdgeTable* fine, const ParallelFor& pf) {
  *fine = EdgeTable{};
  const std::size_t nv = mesh.vertex_count(), nt = mesh.triangle_count(), ne = edges.keys.size();
  const VertexIndex* T = mesh.triangles.data();
  if (edges.of_corner.size() != 3 * nt || edges.faces.size() != ne || edges.corners.size() != 2 * ne) return false;
  // Fine edges: each coarse edge (a, b) gives (a, ab) and (b, ab), numbered 0 .. 2 ne - 1 by their
  // smaller end, an old vertex, then by the edge (a vertex's edges where it is the larger end all
  // come before those where it is the smaller one in key order, so one fill in edge order numbers
  // both); each triangle gives three inner edges between its edge points, numbered from 2 ne by
  // their smaller edge point, then by the other.
  if (nv + ne >= 0xffffffffu || 12 * nt >= 0xffffffffu || 2 * ne + 3 * nt >= 0xffffffffu) return false;
  const auto lo = [&](std::size_t e) { return edges.low(e); };
  const auto hi = [&](std::size_t e) { return edges.high(e); };
  const auto opposite = [&](std::uint32_t c) { return T[c - c % 3 + (c % 3 + 2) % 3]; };
  // Clean: no repeated vertex in a triangle (an edge (a, a)), at most two faces per edge, and the
  // two faces of an edge not on the same three vertices (they would share their inner edges).
  std::vector<char> unclean(ne ? (ne + 65535) / 65536 : 0, 0);
  pf(unclean.size(), 1, [&](std::size_t b, std::size_t end) {
    for (std::size_t k = b; k < end; ++k)
      for (std::size_t e = 65536 * k; e < std::min(ne, 65536 * (k + 1)); ++e)
        if (lo(e) == hi(e) || edges.faces[e] > 2 || edges.faces[e] == 0 ||
            (edges.faces[e] == 2 && opposite(edges.corners[2 * e]) == opposite(edges.corners[2 * e + 1])))
          unclean[k] = 1;
  });
  if (std::find(unclean.begin(), unclean.end(), 1) != unclean.end()) return false;

  std::vector<std::uint32_t> slot(nv + 1, 0);
  for (std::size_t e = 0; e < ne; ++e) {
    ++slot[lo(e) + 1];
    ++slot[hi(e) + 1];
  }
  for (std::size_t v = 0; v < nv; ++v) slot[v + 1] += slot[v];
  Buffer<std::uint32_t> id_lo(ne), id_hi(ne);
  for (std::size_t e = 0; e < ne; ++e) {
    id_lo[e] = slot[lo(e)]++;
    id_hi[e] = slot[hi(e)]++;
  }
  std::vector<std::uint32_t>().swap(slot);
  // Inner edges of the faces of coarse edge e whose other end is a larger edge.
  const auto partners = [&](std::size_t e, std::uint32_t* other, int* pair_corner0, std::size_t* tri) {
    int n = 0;
    for (std::uint32_t k = 0; k < edges.faces[e]; ++k) {
      const std::uint32_t c = edges.corners[2 * e + k];
      const std::size_t t = c / 3;
      const int i = static_cast<int>(c % 3);
      for (int j : {(i + 1) % 3, (i + 2) % 3}) {
        const std::uint32_t o = edges.of_corner[3 * t + j];
        if (o <= e) continue;
        // The inner edge between the points of t's edges i and j: its two fine corners.
        const int pair = i + j;  // {0,1} -> 1, {0,2} -> 2, {1,2} -> 3
        static constexpr int kFirst[4] = {0, 5, 1, 6};
        other[n] = o;
        pair_corner0[n] = kFirst[pair];
        tri[n] = t;
        ++n;
      }
    }
    return n;
  };
  Buffer<std::uint32_t> inner(ne + 1);
  inner[0] = 0;
  pf(ne, 65536, [&](std::size_t b, std::size_t end) {
    std::uint32_t o[4];
    int c0[4];
    std::size_t t[4];
    for (std::size_t e = b; e < end; ++e) inner[e + 1] = static_cast<std::uint32_t>(partners(e, o, c0, t));
  });
  for (std::size_t e = 0; e < ne; ++e) inner[e + 1] += inner[e];
  if (inner[ne] != 3 * nt) return false;  // (a clean mesh has three per triangle)

  const std::size_t fine_edges = 2 * ne + 3 * nt;
  EdgeTable& f = *fine;
  f.keys.resize(fine_edges);
  f.faces.resize(fine_edges);
  f.corners.resize(2 * fine_edges);
  f.of_corner.resize(12 * nt);
  pf(ne, 16384, [&](std::size_t b, std::size_t end) {
    std::uint32_t o[4];
    int c0[4];
    std::size_t t[4];
    for (std::size_t e = b; e < end; ++e) {
      const std::uint64_t point = nv + e;
      const std::uint32_t a = id_lo[e], z = id_hi[e];
      f.keys[a] = std::uint64_t(lo(e)) << 32 | point;
      f.keys[z] = std::uint64_t(hi(e)) << 32 | point;
      f.faces[a] = f.faces[z] = edges.faces[e];
      f.corners[2 * a + 1] = f.corners[2 * z + 1] = EdgeTable::kNoCorner;
      for (std::uint32_t k = 0; k < edges.faces[e]; ++k) {
        // Coarse corner i of t runs from T[i] to T[i+1]; its halves are fine corner i of child i
        // and fine corner i of child i+1.
        const std::uint32_t c = edges.corners[2 * e + k];
        const std::uint32_t t0 = c - c % 3, i = c % 3;
        const std::uint32_t from = 12 * (t0 / 3) + 4 * i, to = 12 * (t0 / 3) + 3 * ((i + 1) % 3) + i;
        const bool starts_low = T[t0 + i] == lo(e);
        f.corners[2 * a + k] = starts_low ? from : to;
        f.corners[2 * z + k] = starts_low ? to : from;
      }
      // Inner edges from this edge's point, ascending by the other point.
      const int n = partners(e, o, c0, t);
      int order[4] = {0, 1, 2, 3};
      for (int j = 1; j < n; ++j)
        for (int k = j; k > 0 && o[order[k]] < o[order[k - 1]]; --k) std::swap(order[k], order[k - 1]);
      for (int j = 0; j < n; ++j) {
        const std::size_t id = 2 * ne + inner[e] + j;
        const int q = order[j];
        f.keys[id] = point << 32 | (nv + o[q]);
        f.faces[id] = 2;
        f.corners[2 * id] = static_cast<std::uint32_t>(12 * t[q]) + c0[q];
        f.corners[2 * id + 1] = static_cast<std::uint32_t>(12 * t[q]) + (c0[q] == 1 ? 11u : c0[q] + 4u);
      }
    }
  });
  // Each fine corner's edge.
  pf(nt, 16384, [&](std::size_t b, std::size_t end) {
    for (std::size_t t = b; t < end; ++t) {
      const std::uint32_t E[3] = {edges.of_corner[3 * t], edges.of_corner[3 * t + 1], edges.of_corner[3 * t + 2]};
      const auto outer = [&](int corner, int side) {  // (vertex T[corner], point of edge E[side])
        return T[3 * t + corner] == lo(E[side]) ? id_lo[E[side]] : id_hi[E[side]];
      };
      const auto between = [&](int x, int y) {  // inner edge between the points of E[x], E[y]
        const std::uint32_t l = std::min(E[x], E[y]), h = std::max(E[x], E[y]);
        std::uint32_t id = static_cast<std::uint32_t>(2 * ne) + inner[l];
        while (f.high(id) != nv + h) ++id;
        return id;
      };
      std::uint32_t* out = f.of_corner.data() + 12 * t;
      out[0] = outer(0, 0), out[1] = between(0, 2), out[2] = outer(0, 2);
      out[3] = outer(1, 0), out[4] = outer(1, 1), out[5] = between(1, 0);
      out[6] = between(2, 1), out[7] = outer(2, 1), out[8] = outer(2, 2);
      out[9] = between(0, 1), out[10] = between(1, 2), out[11] = between(2, 0);
    }
  });
  return true;
}

VertexEdges vertex_edges(const EdgeTable& edges, std::size_t nv) {
  // A vertex's edges where it is the larger end all precede those where it is the smaller one
  // (keys are sorted by smaller end): first its edges by larger end (a bucket list, ascending),
  // then its run of edges by smaller end.
  const std::size_t ne = edges.keys.size();
  VertexEdges ve;
  ve.hi_start.assign(nv + 1, 0u);
  ve.lo_start.assign(nv + 1, 0u);
  ve.hi_edges.resize(ne);
  for (std::size_t e = 0; e < ne; ++e) {
    ++ve.hi_start[edges.high(e) + 1];
    ++ve.lo_start[edges.low(e) + 1];
  }
  for (std::size_t v = 0; v < nv; ++v) {
    ve.hi_start[v + 1] += ve.hi_start[v];
    ve.lo_start[v + 1] += ve.lo_start[v];
  }
  Buffer<std::uint32_t> fill(ve.hi_start.begin(), ve.hi_start.end() - 1);
  for (std::size_t e = 0; e < ne; ++e) ve.hi_edges[fill[edges.high(e)]++] = static_cast<std::uint32_t>(e);
  return ve;
}

TriangleMesh loop_subdivide(const TriangleMesh& mesh, const ParallelFor& pf) {
  return loop_subdivide(mesh, build_edge_table(mesh.triangles, pf), pf);
}

TriangleMesh loop_subdivide(const TriangleMesh& mesh, const EdgeTable& edges, const ParallelFor& pf) {
  const std::size_t nv = mesh.vertex_count(), nt = mesh.triangle_count();
  const std::size_t ne = edges.keys.size();
  const float* X = mesh.xyz.data();
  const VertexIndex* T = mesh.triangles.data();

  TriangleMesh out;
  out.xyz.resize(3 * (nv + ne));

  // Edge points.
  pf(ne, 16384, [&](std::size_t b, std::size_t end) {
    for (std::size_t e = b; e < end; ++e) store3(out.xyz.data() + 3 * (nv + e), loop_edge_point(X, T, edges, e));
  });
  // Vertex rules, per vertex in parallel, without per-vertex accumulators: each vertex gathers
  // its sums in edge order from its edge lists.
  const VertexEdges ve = vertex_edges(edges, nv);
  pf(nv, 16384, [&](std::size_t b, std::size_t end) {
    for (std::size_t i = b; i < end; ++i) store3(out.xyz.data() + 3 * i, loop_vertex_point(X, edges, ve, i));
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
  // Each level's edge table is derived from the one before (linear, no sort) when it can be.
  EdgeTable edges = build_edge_table(mesh.triangles, pf);
  TriangleMesh m = loop_subdivide(mesh, edges, pf);
  TriangleMesh coarse;
  for (int i = 1; i < levels; ++i) {
    EdgeTable fine;
    if (!subdivided_edge_table(i == 1 ? mesh : coarse, edges, &fine, pf)) fine = build_edge_table(m.triangles, pf);
    edges = std::move(fine);
    coarse = std::move(m);
    m = loop_subdivide(coarse, edges, pf);
  }
  return m;
}

}  // namespace dermis
