// The similarity of `dermis transform`.
#include "kernels/transform.hpp"

#include <cmath>

namespace dermis {

void apply_similarity(const Similarity& t, Span<float> xyz) {
  const double deg = M_PI / 180.0;
  const double ax = t.rotate_degrees.x * deg, ay = t.rotate_degrees.y * deg, az = t.rotate_degrees.z * deg;
  for (std::size_t i = 0; i + 2 < xyz.size(); i += 3) {
    Vec3 p = load3(xyz.data() + i) * t.scale;
    p = {p.x, std::cos(ax) * p.y - std::sin(ax) * p.z, std::sin(ax) * p.y + std::cos(ax) * p.z};
    p = {std::cos(ay) * p.x + std::sin(ay) * p.z, p.y, -std::sin(ay) * p.x + std::cos(ay) * p.z};
    p = {std::cos(az) * p.x - std::sin(az) * p.y, std::sin(az) * p.x + std::cos(az) * p.y, p.z};
    store3(xyz.data() + i, p + t.translate);
  }
}

}  // namespace dermis
