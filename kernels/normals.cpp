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

namespace {
double corner_angle(const Vec3& p, const Vec3& q, const Vec3& r) {
  const Vec3 u = q - p, v = r - p;
  return std::atan2(norm(cross(u, v)), dot(u, v));
}
}  // namespace

void vertex_normals(Span<const float> xyz, Span<const VertexIndex> triangles, NormalWeighting weighting,
                    Span<float> normals, const ParallelFor& pf) {
  const std::size_t vertex_count = xyz.size() / 3;
  const std::size_t nt = triangles.size() / 3;
  std::vector<Vec3> acc(vertex_count);
  std::vector<std::uint32_t> count(vertex_count, 0);
  // Chunk by chunk: the corners' weighted face normals in parallel, then their sums in triangle
  // order (a fixed order of additions, so any split gives the same bits).
  constexpr std::size_t kChunk = std::size_t(1) << 16;
  std::vector<Vec3> corner(3 * std::min(nt, kChunk));
  std::vector<char> usable(std::min(nt, kChunk));
  for (std::size_t t0 = 0; t0 < nt; t0 += kChunk) {
    const std::size_t n = std::min(kChunk, nt - t0);
    pf(n, 4096, [&](std::size_t b, std::size_t e) {
      for (std::size_t k = b; k < e; ++k) {
        const VertexIndex* f = triangles.data() + 3 * (t0 + k);
        const Vec3 a = load3(xyz.data(), f[0]), bb = load3(xyz.data(), f[1]), c = load3(xyz.data(), f[2]);
        const Vec3 nn = face_normal(a, bb, c);
        usable[k] = dot(nn, nn) != 0;
        if (weighting == NormalWeighting::kEqual) {
          corner[3 * k] = corner[3 * k + 1] = corner[3 * k + 2] = nn;
        } else {
          corner[3 * k] = nn * corner_angle(a, bb, c);
          corner[3 * k + 1] = nn * corner_angle(bb, c, a);
          corner[3 * k + 2] = nn * corner_angle(c, a, bb);
        }
      }
    });
    for (std::size_t k = 0; k < n; ++k) {
      if (!usable[k]) continue;
      const VertexIndex* f = triangles.data() + 3 * (t0 + k);
      for (int j = 0; j < 3; ++j) {
        ++count[f[j]];
        acc[f[j]] += corner[3 * k + j];
      }
    }
  }
  // Faces that cancel (a fin of two opposite faces) leave a rounding residue whose direction is
  // noise: such a vertex has no normal. Equal weights sum unit vectors, so |sum| is compared with
  // their count; angle weights with count * pi.
  const double scale = weighting == NormalWeighting::kEqual ? 1.0 : M_PI;
  pf(vertex_count, 8192, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
      const bool defined = norm(acc[i]) > 1e-6 * scale * count[i];
      store3(normals.data() + 3 * i, defined ? normalized(acc[i]) : Vec3{});
    }
  });
}

}  // namespace dermis
