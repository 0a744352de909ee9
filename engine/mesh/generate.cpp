// The procedural scan-like surface of demos and derived benchmarks.
#include "engine/mesh/generate.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "engine/parallel.hpp"
#include "formats/interrupt.hpp"
#include "formats/ply.hpp"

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

ScanLikeGrid scan_like_grid(std::size_t target_triangles, std::uint32_t seed) {
  // A (cols x rows) grid has 2 (cols - 1)(rows - 1) triangles; rows = 1.25 cols.
  const double cells = std::max<double>(2, double(target_triangles) / 2.0);
  ScanLikeGrid g;
  g.cols = std::max<std::size_t>(2, static_cast<std::size_t>(std::sqrt(cells / 1.25)) + 1);
  g.rows = std::max<std::size_t>(2, static_cast<std::size_t>(1.25 * double(g.cols - 1)) + 1);
  g.seed = seed;
  return g;
}

void ScanLikeGrid::vertex_rows(std::size_t j0, std::size_t j1, float* out) const {
  for (std::size_t j = j0; j < j1; ++j) {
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
      float* p = out + 3 * ((j - j0) * cols + i);
      p[0] = static_cast<float>(x);
      p[1] = static_cast<float>(y);
      p[2] = static_cast<float>(z);
    }
  }
}

void ScanLikeGrid::triangle_rows(std::size_t j0, std::size_t j1, VertexIndex* out) const {
  for (std::size_t j = j0; j < j1; ++j) {
    for (std::size_t i = 0; i + 1 < cols; ++i) {
      const VertexIndex a = static_cast<VertexIndex>(j * cols + i), b = a + 1;
      const VertexIndex c = static_cast<VertexIndex>(a + cols), d = c + 1;
      const VertexIndex tri[6] = {a, b, d, a, d, c};
      std::copy(tri, tri + 6, out + 6 * ((j - j0) * (cols - 1) + i));
    }
  }
}

void write_scan_like_ply(const std::string& path, const ScanLikeGrid& g, const std::string& comment) {
  PlyWriter w(path, g.vertices(), g.triangles(), comment);
  const std::size_t band = std::max<std::size_t>(1, (std::size_t(1) << 20) / g.cols);
  std::vector<float> xyz;
  std::vector<VertexIndex> tris;
  for (std::size_t j = 0; j < g.rows; j += band) {
    const std::size_t e = std::min(g.rows, j + band);
    xyz.resize(3 * (e - j) * g.cols);
    parallel_for(e - j, 16, [&](const IndexRange& r) { g.vertex_rows(j + r.begin(), j + r.end(), xyz.data() + 3 * r.begin() * g.cols); });
    w.write_vertices(xyz.data(), (e - j) * g.cols);
    throw_if_interrupted();
  }
  for (std::size_t j = 0; j + 1 < g.rows; j += band) {
    const std::size_t e = std::min(g.rows - 1, j + band);
    tris.resize(6 * (e - j) * (g.cols - 1));
    parallel_for(e - j, 16, [&](const IndexRange& r) { g.triangle_rows(j + r.begin(), j + r.end(), tris.data() + 6 * r.begin() * (g.cols - 1)); });
    w.write_triangles(tris.data(), 2 * (e - j) * (g.cols - 1));
    throw_if_interrupted();
  }
  w.commit();
}

TriangleMesh generate_scan_like(std::size_t target_triangles, std::uint32_t seed) {
  const ScanLikeGrid g = scan_like_grid(target_triangles, seed);
  TriangleMesh m;
  m.xyz.resize(3 * g.vertices());
  g.vertex_rows(0, g.rows, m.xyz.data());
  m.triangles.resize(3 * g.triangles());
  g.triangle_rows(0, g.rows - 1, m.triangles.data());
  return m;
}

}  // namespace dermis
