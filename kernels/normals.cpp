// Vertex normals: equal-weight (the thesis) or angle-weighted face averages.
#include "kernels/normals.hpp"

#include <algorithm>
#include <vector>

namespace dermis {

const char* to_string(NormalWeighting w) {
  return w == NormalWeighting::kAngle ? "angle" : "equal";
}

Vec3 face_normal(const Vec3& a, const Vec3& b, const Vec3& c) {
  return normalized(cross(b - a, c - a));
}

double corner_angle(const Vec3& p, const Vec3& q, const Vec3& r) {
  const Vec3 u = q - p, v = r - p;
  return std::atan2(norm(cross(u, v)), dot(u, v));
}

void vertex_normals(Span<const float> xyz, Span<const VertexIndex> triangles, NormalWeighting weighting,
                    Span<float> normals, const ParallelFor& pf) {
  const std::size_t vertex_count = xyz.size() / 3;
  const std::size_t nt = triangles.size() / 3;
  // Per-vertex sums, zeroed in parallel (the first touch of their pages is most of the cost).
  Buffer<double> acc(3 * vertex_count);
  Buffer<std::uint32_t> count(vertex_count);
  pf(vertex_count, 1 << 16, [&](std::size_t b, std::size_t e) {
    std::fill(acc.data() + 3 * b, acc.data() + 3 * e, 0.0);
    std::fill(count.data() + b, count.data() + e, 0u);
  });
  // Chunk by chunk: the corners' weighted face normals in parallel, then their sums in triangle
  // order (a fixed order of additions, so any split gives the same bits). The sums are split by
  // vertex range: each part reads the whole chunk and adds the corners of its own vertices.
  constexpr std::size_t kChunk = std::size_t(1) << 16;
  const bool equal = weighting == NormalWeighting::kEqual;
  const int per_triangle = equal ? 1 : 3;  // equal weights: one normal serves the three corners
  std::vector<Vec3> corner(per_triangle * std::min(nt, kChunk));
  std::vector<char> usable(std::min(nt, kChunk));
  const std::size_t vertex_part = std::max<std::size_t>((vertex_count + 1) / 2, 1 << 16);
  for (std::size_t t0 = 0; t0 < nt; t0 += kChunk) {
    const std::size_t n = std::min(kChunk, nt - t0);
    pf(n, 4096, [&](std::size_t b, std::size_t e) {
      for (std::size_t k = b; k < e; ++k) {
        const VertexIndex* f = triangles.data() + 3 * (t0 + k);
        const Vec3 a = load3(xyz.data(), f[0]), bb = load3(xyz.data(), f[1]), c = load3(xyz.data(), f[2]);
        const Vec3 nn = face_normal(a, bb, c);
        usable[k] = dot(nn, nn) != 0;
        if (equal) {
          corner[k] = nn;
        } else {
          corner[3 * k] = nn * corner_angle(a, bb, c);
          corner[3 * k + 1] = nn * corner_angle(bb, c, a);
          corner[3 * k + 2] = nn * corner_angle(c, a, bb);
        }
      }
    });
    pf(vertex_count, vertex_part, [&](std::size_t v0, std::size_t v1) {
      for (std::size_t k = 0; k < n; ++k) {
        if (!usable[k]) continue;
        const VertexIndex* f = triangles.data() + 3 * (t0 + k);
        for (int j = 0; j < 3; ++j) {
          const VertexIndex v = f[j];
          if (v < v0 || v >= v1) continue;
          ++count[v];
          const Vec3& c = corner[equal ? k : 3 * k + j];
          acc[3 * v] += c.x;
          acc[3 * v + 1] += c.y;
          acc[3 * v + 2] += c.z;
        }
      }
    });
  }
  // Faces that cancel (a fin of two opposite faces) leave a rounding residue whose direction is
  // noise: such a vertex has no normal. Equal weights sum unit vectors, so |sum| is compared with
  // their count; angle weights with count * pi.
  const double scale = weighting == NormalWeighting::kEqual ? 1.0 : M_PI;
  pf(vertex_count, 8192, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
      const Vec3 sum{acc[3 * i], acc[3 * i + 1], acc[3 * i + 2]};
      const bool defined = norm(sum) > 1e-6 * scale * count[i];
      store3(normals.data() + 3 * i, defined ? normalized(sum) : Vec3{});
    }
  });
}

}  // namespace dermis
