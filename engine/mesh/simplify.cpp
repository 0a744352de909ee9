// Control models by meshoptimizer's quadric simplifier, with border extension.
#include "engine/mesh/simplify.hpp"

#include <meshoptimizer.h>

#include <algorithm>
#include <array>

#include "formats/error.hpp"
#include "kernels/border.hpp"
#include "kernels/mesh_stats.hpp"

namespace dermis {

namespace {

// Collapses (meshoptimizer's quadric simplifier, then its sloppy one when topology locks the
// collapses above the target) `in` to about target_triangles; a target at or above the input's
// count leaves it as it is.
std::vector<unsigned int> collapse(const std::vector<unsigned int>& in, const std::vector<float>& xyz, std::size_t target_triangles,
                                   float* err, bool* sloppy, bool* copied) {
  const std::size_t ni = in.size(), nv = xyz.size() / 3;
  const std::size_t target_indices = 3 * std::max<std::size_t>(1, target_triangles);
  if (target_indices >= ni) {
    *copied = true;
    return in;
  }
  *copied = false;
  std::vector<unsigned int> out(ni);
  std::size_t n = meshopt_simplify(out.data(), in.data(), ni, xyz.data(), nv, 12, target_indices, 1.0f, 0, err);
  if (n > target_indices + target_indices / 10) {
    float err2 = 0;
    std::vector<unsigned int> mid(out.begin(), out.begin() + static_cast<std::ptrdiff_t>(n));
    n = meshopt_simplifySloppy(out.data(), mid.data(), mid.size(), xyz.data(), nv, 12, target_indices, 1.0f, &err2);
    *err = std::max(*err, err2);
    *sloppy = true;
  }
  out.resize(n);
  return out;
}

// Collapses can leave fins (two faces on the same three vertices) and needle triangles with a
// repeated index; a control keeps neither (their normals cancel or are undefined).
void drop_fins_and_needles(std::vector<unsigned int>* out_) {
  std::vector<unsigned int>& out = *out_;
  const std::size_t n = out.size();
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
}

// The vertices `indices` uses, in first-use order.
TriangleMesh compact(const std::vector<unsigned int>& indices, const std::vector<float>& xyz) {
  const std::size_t unique = xyz.size() / 3, n = indices.size();
  std::vector<unsigned int> fetch(unique);
  const std::size_t used = meshopt_optimizeVertexFetchRemap(fetch.data(), indices.data(), n, unique);
  TriangleMesh r;
  r.xyz.resize(3 * used);
  meshopt_remapVertexBuffer(r.xyz.data(), xyz.data(), unique, 12, fetch.data());
  r.triangles.resize(n);
  meshopt_remapIndexBuffer(r.triangles.data(), indices.data(), n, fetch.data());
  return r;
}

}  // namespace

TriangleMesh simplify_mesh(const TriangleMesh& mesh, const SimplifySettings& settings, SimplifyReport* report) {
  const std::size_t nv = mesh.vertex_count();
  const std::size_t ni = mesh.triangles.size();
  // Weld exact duplicates.
  std::vector<unsigned int> remap(nv);
  const std::size_t unique = meshopt_generateVertexRemap(remap.data(), mesh.triangles.data(), ni, mesh.xyz.data(), nv, 12);
  std::vector<unsigned int> indices(ni);
  meshopt_remapIndexBuffer(indices.data(), mesh.triangles.data(), ni, remap.data());
  std::vector<float> xyz(3 * unique);
  meshopt_remapVertexBuffer(xyz.data(), mesh.xyz.data(), nv, 12, remap.data());

  // The target counts the border extension's triangles (two per boundary edge): a first
  // collapse to the target measures the border, a second one from the input to the target less
  // that border (once more if the border grew). A target at or above the input's count copies
  // the input, whose border then adds to it.
  float err = 0;
  bool sloppy = false, copied = false;
  std::vector<unsigned int> core = collapse(indices, xyz, settings.target_triangles, &err, &sloppy, &copied);
  drop_fins_and_needles(&core);
  TriangleMesh r = compact(core, xyz);
  BorderExtension ext;
  TriangleMesh extended = settings.border_width > 0 ? extend_border(r, settings.border_width, 1, &ext) : r;
  for (int pass = 0; pass < 2 && !copied && extended.triangle_count() > settings.target_triangles; ++pass) {
    const std::size_t border = extended.triangle_count() - r.triangle_count();
    // A mesh of many small pieces has so much border that its extension alone fills the target:
    // the core would collapse to a triangle or none. Said, not written as such a control.
    if (settings.target_triangles <= border + 1)
      throw SettingsError("simplify", "the border extension of the mesh simplified to " + std::to_string(settings.target_triangles) + " triangles takes " +
                                          std::to_string(border) + " triangles alone (two per boundary edge: the mesh has many small pieces, or the target is tiny), " +
                                          "so nothing of the mesh would be left; use --border-extension 0, or a target of at least the input's " +
                                          std::to_string(mesh.triangle_count()) + " triangles, which copies it with its border");
    const std::size_t core_target = settings.target_triangles - border;
    err = 0;
    sloppy = false;
    core = collapse(indices, xyz, core_target, &err, &sloppy, &copied);
    drop_fins_and_needles(&core);
    r = compact(core, xyz);
    extended = extend_border(r, settings.border_width, 1, &ext);
  }
  if (settings.border_width <= 0) ext.boundary_edges = mesh_stats(r.xyz, r.triangles).boundary_edges;
  if (report) {
    report->boundary_edges = ext.boundary_edges;
    report->border_triangles = ext.added_triangles;
    report->input_triangles = mesh.triangle_count();
    report->output_triangles = extended.triangle_count();
    report->output_vertices = extended.vertex_count();
    report->relative_error = err;
    report->sloppy = sloppy;
    report->copied = copied;
  }
  return extended;
}

}  // namespace dermis
