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
                    Span<float> normals) {
  const std::size_t vertex_count = xyz.size() / 3;
  std::vector<Vec3> acc(vertex_count);
  std::vector<std::uint32_t> count(vertex_count, 0);
  for (std::size_t t = 0; t + 2 < triangles.size(); t += 3) {
    const VertexIndex i0 = triangles[t], i1 = triangles[t + 1], i2 = triangles[t + 2];
    const Vec3 a = load3(xyz.data(), i0), b = load3(xyz.data(), i1), c = load3(xyz.data(), i2);
    const Vec3 n = face_normal(a, b, c);
    if (dot(n, n) == 0) continue;
    ++count[i0]; ++count[i1]; ++count[i2];
    if (weighting == NormalWeighting::kEqual) {
      acc[i0] += n; acc[i1] += n; acc[i2] += n;
    } else {
      acc[i0] += n * corner_angle(a, b, c);
      acc[i1] += n * corner_angle(b, c, a);
      acc[i2] += n * corner_angle(c, a, b);
    }
  }
  // Faces that cancel (a fin of two opposite faces) leave a rounding residue whose direction is
  // noise: such a vertex has no normal. Equal weights sum unit vectors, so |sum| is compared with
  // their count; angle weights with count * pi.
  for (std::size_t i = 0; i < vertex_count; ++i) {
    const double scale = weighting == NormalWeighting::kEqual ? 1.0 : M_PI;
    const bool defined = norm(acc[i]) > 1e-6 * scale * count[i];
    store3(normals.data() + 3 * i, defined ? normalized(acc[i]) : Vec3{});
  }
}

}  // namespace dermis
