// The procedural scan-like surface of demos and derived benchmarks.
#include "engine/mesh/generate.hpp"

#include <cmath>

namespace dermis {

namespace {
double hash_noise(std::uint32_t i, std::uint32_t j, std::uint32_t seed) {
  std::uint32_t h = i * 0x8da6b343u ^ j * 0xd8163841u ^ seed * 0xcb1ab31fu;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return double(h & 0xffffff) / double(0xffffff) - 0.5;
}
}  // namespace

TriangleMesh generate_scan_like(std::size_t target_triangles, std::uint32_t seed) {
  // A (cols x rows) grid has 2 (cols - 1)(rows - 1) triangles; rows = 1.25 cols.
  const double cells = std::max<double>(2, double(target_triangles) / 2.0);
  const std::size_t cols = std::max<std::size_t>(2, static_cast<std::size_t>(std::sqrt(cells / 1.25)) + 1);
  const std::size_t rows = std::max<std::size_t>(2, static_cast<std::size_t>(1.25 * double(cols - 1)) + 1);
  TriangleMesh m;
  m.xyz.resize(3 * cols * rows);
  for (std::size_t j = 0; j < rows; ++j) {
    for (std::size_t i = 0; i < cols; ++i) {
      const double x = -1.0 + 2.0 * double(i) / double(cols - 1);
      const double y = -1.25 + 2.5 * double(j) / double(rows - 1);
      double z = 0.6 * std::sqrt(std::max(0.0, 1.0 - 0.5 * x * x - 0.35 * y * y));
      z += 0.22 * std::exp(-(x * x / 0.015 + (y + 0.05) * (y + 0.05) / 0.12));          // nose
      z -= 0.06 * std::exp(-((x - 0.35) * (x - 0.35) / 0.02 + (y - 0.3) * (y - 0.3) / 0.01));  // eye sockets
      z -= 0.06 * std::exp(-((x + 0.35) * (x + 0.35) / 0.02 + (y - 0.3) * (y - 0.3) / 0.01));
      z += 0.02 * std::exp(-(x * x / 0.05 + (y + 0.55) * (y + 0.55) / 0.004));          // lips
      z += 0.0025 * std::sin(157.0 * x) * std::sin(171.0 * y) + 0.0012 * std::sin(431.0 * x + 389.0 * y);
      z += 0.0008 * hash_noise(static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(j), seed);
      float* p = m.xyz.data() + 3 * (j * cols + i);
      p[0] = static_cast<float>(x);
      p[1] = static_cast<float>(y);
      p[2] = static_cast<float>(z);
    }
  }
  m.triangles.reserve(6 * (cols - 1) * (rows - 1));
  for (std::size_t j = 0; j + 1 < rows; ++j) {
    for (std::size_t i = 0; i + 1 < cols; ++i) {
      const VertexIndex a = static_cast<VertexIndex>(j * cols + i), b = a + 1;
      const VertexIndex c = static_cast<VertexIndex>(a + cols), d = c + 1;
      m.triangles.insert(m.triangles.end(), {a, b, d, a, d, c});
    }
  }
  return m;
}

}  // namespace dermis
