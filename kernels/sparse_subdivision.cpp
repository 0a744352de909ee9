// The last subdivision level at the asked triangles: their corners' positions and normals, and
// the positions of those corners' neighbours that the normals need.
#include "kernels/sparse_subdivision.hpp"

#include "kernels/ranked_bits.hpp"

#include <algorithm>
#include <vector>

namespace dermis {

void subdivide_keeping_edges(const TriangleMesh& base, int levels, TriangleMesh* mesh, EdgeTable* edges, const ParallelFor& pf) {
  // As loop_subdivide(base, levels - 1), keeping the last level's edge table.
  *mesh = base;
  *edges = build_edge_table(base.triangles, pf);
  for (int i = 1; i < levels; ++i) {
    TriangleMesh fine_mesh = loop_subdivide(*mesh, *edges, pf);
    EdgeTable fine;
    if (!subdivided_edge_table(*mesh, *edges, &fine, pf)) fine = build_edge_table(fine_mesh.triangles, pf);
    *mesh = std::move(fine_mesh);
    *edges = std::move(fine);
  }
}

namespace {

struct Fine {
  const TriangleMesh& coarse;
  const EdgeTable& edges;
  const VertexEdges& ve;
  std::size_t nv;  // coarse vertices: fine vertex v < nv is coarse vertex v's point, nv + e edge e's

  // The corners of fine triangle f, as loop_subdivide lists them.
  void corners(std::size_t f, VertexIndex out[3]) const {
    const std::size_t p = f >> 2, k = f & 3;
    const VertexIndex* T = coarse.triangles.data() + 3 * p;
    const VertexIndex ab = static_cast<VertexIndex>(nv + edges.of_corner[3 * p]);
    const VertexIndex bc = static_cast<VertexIndex>(nv + edges.of_corner[3 * p + 1]);
    const VertexIndex ca = static_cast<VertexIndex>(nv + edges.of_corner[3 * p + 2]);
    const VertexIndex quad[12] = {T[0], ab, ca, ab, T[1], bc, ca, bc, T[2], ab, bc, ca};
    std::copy(quad + 3 * k, quad + 3 * k + 3, out);
  }
  // The fine triangles around fine vertex x, ascending (vertex_normals' order of sums).
  // `scratch` holds the coarse triangles around a coarse vertex.
  template <class F>
  void around(std::size_t x, std::vector<std::uint32_t>* scratch, F&& f) const {
    if (x >= nv) {
      // An edge point: in each face of its edge (corners ascending), the children holding it.
      const std::size_t e = x - nv;
      static constexpr std::uint32_t kChildren[3][3] = {{0, 1, 3}, {1, 2, 3}, {0, 2, 3}};
      for (std::uint32_t k = 0; k < std::min<std::uint32_t>(edges.faces[e], 2); ++k) {
        const std::uint32_t c = edges.corners[2 * e + k];
        for (std::uint32_t child : kChildren[c % 3]) f(4 * std::size_t(c / 3) + child);
      }
      return;
    }
    // A coarse vertex's point: the child at its corner of each coarse triangle around it, which
    // are the faces of its edges.
    std::vector<std::uint32_t>& tri = *scratch;
    tri.clear();
    const auto faces_of = [&](std::uint32_t e) {
      for (std::uint32_t k = 0; k < std::min<std::uint32_t>(edges.faces[e], 2); ++k) tri.push_back(edges.corners[2 * e + k] / 3);
    };
    for (std::uint32_t k = ve.hi_start[x]; k < ve.hi_start[x + 1]; ++k) faces_of(ve.hi_edges[k]);
    for (std::uint32_t e = ve.lo_start[x]; e < ve.lo_start[x + 1]; ++e) faces_of(e);
    std::sort(tri.begin(), tri.end());
    tri.erase(std::unique(tri.begin(), tri.end()), tri.end());
    for (std::uint32_t p : tri) {
      const VertexIndex* T = coarse.triangles.data() + 3 * std::size_t(p);
      f(4 * std::size_t(p) + (T[0] == x ? 0 : T[1] == x ? 1 : 2));
    }
  }
};

}  // namespace

bool subdivide_sparse(const TriangleMesh& coarse, const EdgeTable& edges, Span<const std::uint32_t> wanted,
                      NormalWeighting weighting, SparseLevel* out, const ParallelFor& pf) {
  *out = SparseLevel{};
  const std::size_t nv = coarse.vertex_count(), nt = coarse.triangle_count(), ne = edges.keys.size();
  if (edges.of_corner.size() != 3 * nt || edges.faces.size() != ne || edges.corners.size() != 2 * ne) return false;
  for (std::size_t e = 0; e < ne; ++e)
    if (edges.faces[e] > 2 || edges.low(e) == edges.high(e)) return false;
  for (std::size_t j = 0; j < wanted.size(); ++j)
    if (wanted[j] >= 4 * nt || (j > 0 && wanted[j] <= wanted[j - 1])) return false;
  const VertexEdges ve = vertex_edges(edges, nv);
  const Fine fine{coarse, edges, ve, nv};
  const std::size_t nf = nv + ne;

  // The wanted triangles' corners (their normals are asked), and every corner of the fine
  // triangles around them (their positions make those normals).
  RankedBits asked(nf), placed(nf);
  for (std::uint32_t f : wanted) {
    VertexIndex c[3];
    fine.corners(f, c);
    for (VertexIndex v : c) asked.add(v);
  }
  // In parts, each into its own set (no atomics), then merged.
  constexpr std::size_t kParts = 8;
  std::vector<RankedBits> part(kParts, RankedBits(nf));
  const std::size_t words = asked.words.size();
  pf(kParts, 1, [&](std::size_t p0, std::size_t p1) {
    std::vector<std::uint32_t> scratch;
    for (std::size_t p = p0; p < p1; ++p)
      asked.for_each(words * p / kParts, words * (p + 1) / kParts, [&](std::size_t x) {
        fine.around(x, &scratch, [&](std::size_t f) {
          VertexIndex c[3];
          fine.corners(f, c);
          for (VertexIndex v : c) part[p].add(v);
        });
      });
  });
  pf(words, 4096, [&](std::size_t w0, std::size_t w1) {
    for (std::size_t w = w0; w < w1; ++w) {
      std::uint64_t bits = asked.words[w];
      for (const RankedBits& b : part) bits |= b.words[w];
      placed.words[w] = bits;
    }
  });
  std::vector<RankedBits>().swap(part);
  const std::size_t n_asked = asked.rank_all(), n_placed = placed.rank_all();

  // Their positions, by the rules loop_subdivide applies.
  const float* X = coarse.xyz.data();
  const VertexIndex* T = coarse.triangles.data();
  Buffer<float> position(3 * n_placed);
  pf(placed.words.size(), 1024, [&](std::size_t w0, std::size_t w1) {
    placed.for_each(w0, w1, [&](std::size_t x) {
      const Vec3 p = x < nv ? loop_vertex_point(X, edges, ve, x) : loop_edge_point(X, T, edges, x - nv);
      store3(position.data() + 3 * std::size_t(placed.rank(x)), p);
    });
  });

  // The asked vertices' normals: vertex_normals' sums, face by face in triangle order.
  out->xyz.resize(3 * n_asked);
  out->normals.resize(3 * n_asked);
  const bool equal = weighting == NormalWeighting::kEqual;
  const double scale = equal ? 1.0 : M_PI;
  pf(asked.words.size(), 1024, [&](std::size_t w0, std::size_t w1) {
    std::vector<std::uint32_t> scratch;
    asked.for_each(w0, w1, [&](std::size_t x) {
      double sum[3] = {0, 0, 0};
      std::uint32_t count = 0;
      fine.around(x, &scratch, [&](std::size_t f) {
        VertexIndex c[3];
        fine.corners(f, c);
        const Vec3 a = load3(position.data(), placed.rank(c[0])), b = load3(position.data(), placed.rank(c[1])),
                   d = load3(position.data(), placed.rank(c[2]));
        const Vec3 nn = face_normal(a, b, d);
        if (dot(nn, nn) == 0) return;
        Vec3 w = nn;
        if (!equal) w = c[0] == x ? nn * corner_angle(a, b, d) : c[1] == x ? nn * corner_angle(b, d, a) : nn * corner_angle(d, a, b);
        ++count;
        sum[0] += w.x;
        sum[1] += w.y;
        sum[2] += w.z;
      });
      const Vec3 s{sum[0], sum[1], sum[2]};
      const bool defined = norm(s) > 1e-6 * scale * count;
      const std::size_t i = asked.rank(x);
      store3(out->normals.data() + 3 * i, defined ? normalized(s) : Vec3{});
      std::copy_n(position.data() + 3 * std::size_t(placed.rank(x)), 3, out->xyz.data() + 3 * i);
    });
  });
  out->triangles.resize(3 * wanted.size());
  pf(wanted.size(), 16384, [&](std::size_t b, std::size_t e) {
    for (std::size_t j = b; j < e; ++j) {
      VertexIndex c[3];
      fine.corners(wanted[j], c);
      for (int k = 0; k < 3; ++k) out->triangles[3 * j + k] = asked.rank(c[k]);
    }
  });
  return true;
}

}  // namespace dermis
