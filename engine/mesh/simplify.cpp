// Control models by meshoptimizer's quadric simplifier, with border extension.
#include "engine/mesh/simplify.hpp"

#include <meshoptimizer.h>

#include <algorithm>
#include <array>

#include "kernels/border.hpp"

namespace dermis {

TriangleMesh simplify_mesh(const TriangleMesh& mesh, const SimplifySettings& settings, SimplifyReport* report) {
  const std::size_t target_triangles = settings.target_triangles;
  const std::size_t nv = mesh.vertex_count();
  const std::size_t ni = mesh.triangles.size();
  // Weld exact duplicates.
  std::vector<unsigned int> remap(nv);
  const std::size_t unique = meshopt_generateVertexRemap(remap.data(), mesh.triangles.data(), ni, mesh.xyz.data(), nv, 12);
  std::vector<unsigned int> indices(ni);
  meshopt_remapIndexBuffer(indices.data(), mesh.triangles.data(), ni, remap.data());
  std::vector<float> xyz(3 * unique);
  meshopt_remapVertexBuffer(xyz.data(), mesh.xyz.data(), nv, 12, remap.data());

  const std::size_t target_indices = 3 * std::max<std::size_t>(1, target_triangles);
  std::vector<unsigned int> out(ni);
  float err = 0;
  std::size_t n = meshopt_simplify(out.data(), indices.data(), ni, xyz.data(), unique, 12, target_indices, 1.0f, 0, &err);
  bool sloppy = false;
  if (n > target_indices + target_indices / 10) {
    float err2 = 0;
    std::vector<unsigned int> in(out.begin(), out.begin() + static_cast<std::ptrdiff_t>(n));
    n = meshopt_simplifySloppy(out.data(), in.data(), in.size(), xyz.data(), unique, 12, target_indices, 1.0f, &err2);
    err = std::max(err, err2);
    sloppy = true;
  }
  out.resize(n);
  // Collapses can leave fins (two faces on the same three vertices) and needle triangles with a
  // repeated index; a control keeps neither (their normals cancel or are undefined).
  {
    std::vector<std::array<unsigned int, 3>> keys(n / 3);
    for (std::size_t t = 0; t < n / 3; ++t) {
      keys[t] = {out[3 * t], out[3 * t + 1], out[3 * t + 2]};
      std::sort(keys[t].begin(), keys[t].end());
    }
    std::vector<std::size_t> order(n / 3);
    for (std::size_t t = 0; t < order.size(); ++t) order[t] = t;
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return keys[a] < keys[b]; });
    std::vector<char> drop(n / 3, 0);
    for (std::size_t i = 0; i < order.size();) {
      std::size_t j = i;
      while (j < order.size() && keys[order[j]] == keys[order[i]]) ++j;
      const auto& k = keys[order[i]];
      if (j - i > 1 || k[0] == k[1] || k[1] == k[2])
        for (std::size_t q = i; q < j; ++q) drop[order[q]] = 1;
      i = j;
    }
    std::size_t w = 0;
    for (std::size_t t = 0; t < n / 3; ++t)
      if (!drop[t]) {
        for (int c = 0; c < 3; ++c) out[w + c] = out[3 * t + c];
        w += 3;
      }
    out.resize(w);
    n = w;
  }
  // Compact the vertices the result uses, in first-use order.
  std::vector<unsigned int> fetch(unique);
  const std::size_t used = meshopt_optimizeVertexFetchRemap(fetch.data(), out.data(), n, unique);
  TriangleMesh r;
  r.xyz.resize(3 * used);
  meshopt_remapVertexBuffer(r.xyz.data(), xyz.data(), unique, 12, fetch.data());
  r.triangles.resize(n);
  meshopt_remapIndexBuffer(r.triangles.data(), out.data(), n, fetch.data());
  BorderExtension ext;
  if (settings.border_width > 0) r = extend_border(r, settings.border_width, 1, &ext);
  if (report) {
    report->boundary_edges = ext.boundary_edges;
    report->border_triangles = ext.added_triangles;
    report->input_triangles = mesh.triangle_count();
    report->output_triangles = r.triangle_count();
    report->output_vertices = r.vertex_count();
    report->relative_error = err;
    report->sloppy = sloppy;
  }
  return r;
}

}  // namespace dermis
