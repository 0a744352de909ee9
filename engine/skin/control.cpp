// Control preparation: subdivision, normals, fingerprint, size figures, mapping data.
#include "engine/skin/control.hpp"

#include <tbb/combinable.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <unordered_map>

#include "engine/parallel.hpp"
#include "engine/spatial/surface_query.hpp"
#include "engine/spatial/triangle_scene.hpp"
#include "formats/checksum.hpp"
#include "formats/error.hpp"
#include "kernels/mesh_stats.hpp"
#include "kernels/sparse_subdivision.hpp"

namespace dermis {

ControlFingerprint fingerprint_of(const TriangleMesh& m) {
  ControlFingerprint f;
  f.vertices = m.vertex_count();
  f.triangles = m.triangle_count();
  // The face list with its vertices renumbered in order of first use, hashed in blocks as it is
  // renumbered: the same for every numbering of the same structure.
  std::vector<VertexIndex> label(m.vertex_count(), kNoTriangle);
  VertexIndex next = 0;
  std::uint64_t h = 0xcbf29ce484222325ull;
  VertexIndex block[3 * 1024];
  for (std::size_t i = 0; i < m.triangles.size(); i += 3 * 1024) {
    const std::size_t n = std::min<std::size_t>(3 * 1024, m.triangles.size() - i);
    for (std::size_t k = 0; k < n; ++k) {
      VertexIndex& l = label[m.triangles[i + k]];
      if (l == kNoTriangle) l = next++;
      block[k] = l;
    }
    h = fnv1a64(block, n * sizeof(VertexIndex), h);
  }
  f.face_hash = h;
  return f;
}

std::uint64_t face_hash_as_listed(const TriangleMesh& m) {
  return fnv1a64(m.triangles.data(), m.triangles.size() * sizeof(VertexIndex));
}

bool same_structure(const ControlFingerprint& recorded, std::uint16_t skin_minor, const TriangleMesh& mesh,
                    const ControlFingerprint& fingerprint) {
  if (skin_minor >= 1) return fingerprint == recorded;
  ControlFingerprint legacy = fingerprint;
  legacy.face_hash = face_hash_as_listed(mesh);
  return legacy == recorded;
}

namespace {

// The sparse control, or false when the mesh has no sparse evaluation (kernels/sparse_subdivision.hpp).
bool prepare_sparse(const TriangleMesh& base, int levels, NormalWeighting weighting, Span<const std::uint32_t> named, Control* c) {
  TriangleMesh coarse;
  EdgeTable edges;
  subdivide_keeping_edges(base, levels, &coarse, &edges, tbb_for);
  SparseLevel fine;
  if (!subdivide_sparse(coarse, edges, named, weighting, &fine, tbb_for)) return false;
  const std::size_t fine_triangles = 4 * coarse.triangle_count();
  c->fingerprint = fingerprint_of(base);
  c->fingerprint.vertices = coarse.vertex_count() + edges.keys.size();
  c->fingerprint.triangles = fine_triangles;
  const std::uint32_t l = static_cast<std::uint32_t>(levels);
  c->fingerprint.face_hash = fnv1a64(&l, sizeof l, c->fingerprint.face_hash);
  c->base_mean_edge = mean_edge_length(base.xyz, base.triangles);
  c->base = base;
  c->levels = levels;
  c->weighting = weighting;
  c->mesh.xyz = std::move(fine.xyz);
  c->mesh.triangles = std::move(fine.triangles);
  c->normals = std::move(fine.normals);
  c->named = RankedBits(fine_triangles);
  for (std::uint32_t t : named) c->named.add(t);
  c->named.rank_all();
  return true;
}

}  // namespace

void reconstruct_records(const Control& c, Span<const MappingRecord> records, Direction direction, Span<float> out, double d_scale,
                         const std::string& source) {
  if (!c.sparse()) {
    reconstruct_points(c.mesh.xyz, c.normals, c.mesh.triangles, records, direction, out, d_scale);
    return;
  }
  std::vector<MappingRecord> local(records.begin(), records.end());
  for (MappingRecord& r : local) {
    if (r.triangle == kNoTriangle) continue;
    if (!c.named.has(r.triangle))
      throw InputError(source, "", "a record names triangle " + std::to_string(r.triangle) + ", which the first pass over the skin did not see");
    r.triangle = static_cast<TriangleIndex>(c.named.rank(r.triangle));
  }
  reconstruct_points(c.mesh.xyz, c.normals, c.mesh.triangles, local, direction, out, d_scale);
}

Control prepare_control(const TriangleMesh& base, int levels, NormalWeighting weighting, bool statistics,
                        Span<const std::uint32_t> named) {
  Control c;
  if (named.size() > 0 && levels > 0 && !statistics && prepare_sparse(base, levels, weighting, named, &c)) return c;
  c = Control{};
  c.base_mean_edge = mean_edge_length(base.xyz, base.triangles);
  c.base = base;
  c.mesh = loop_subdivide(base, levels, tbb_for);
  c.levels = levels;
  c.weighting = weighting;
  c.normals.resize(c.mesh.xyz.size());
  // The normals (parallel inside) beside the statistics, which are serial sums. The normals run
  // on this thread: their large buffers then come from the main heap, whose freed pages the
  // next arrays reuse (a worker thread's arena would map them afresh: glibc's arenas other
  // than the main one hold at most 64 MB).
  tbb::task_group side;
  side.run([&] {
    // The subdivided structure follows from the base's and the level count: hashing the base
    // (4^levels times smaller) instead of the subdivided face list costs a 16th of it at 2 levels.
    c.fingerprint = fingerprint_of(c.base);
    c.fingerprint.vertices = c.mesh.vertex_count();
    c.fingerprint.triangles = c.mesh.triangle_count();
    if (levels > 0) {
      const std::uint32_t l = static_cast<std::uint32_t>(levels);
      c.fingerprint.face_hash = fnv1a64(&l, sizeof l, c.fingerprint.face_hash);
    }
    c.diagonal = bounding_box(c.mesh.xyz).diagonal();
  });
  if (statistics) side.run([&] {
    // mean_edge_length and the area in one pass over the triangles (each sum in its own order,
    // as the separate loops take them).
    const float* X = c.mesh.xyz.data();
    double edges = 0, area = 0;
    std::size_t n = 0;
    for (std::size_t t = 0; t < c.mesh.triangle_count(); ++t) {
      const VertexIndex* f = &c.mesh.triangles[3 * t];
      const Vec3 p[3] = {load3(X, f[0]), load3(X, f[1]), load3(X, f[2])};
      for (int k = 0; k < 3; ++k) edges += norm(p[k] - p[(k + 1) % 3]);
      n += 3;
      area += 0.5 * norm(cross(p[1] - p[0], p[2] - p[0]));
    }
    c.mean_edge = n ? edges / double(n) : 0;
    c.size = std::sqrt(area);
  });
  vertex_normals(c.mesh.xyz, c.mesh.triangles, weighting, c.normals, tbb_for);
  side.wait();
  return c;
}

MappingTriangle mapping_triangle(const Control& c, TriangleIndex t) {
  const VertexIndex* f = c.mesh.triangles.data() + 3 * std::size_t(t);
  const float* X = c.mesh.xyz.data();
  const float* N = c.normals.data();
  return make_mapping_triangle(load3(X, f[0]), load3(X, f[1]), load3(X, f[2]), load3(N, f[0]), load3(N, f[1]), load3(N, f[2]));
}

std::vector<MappingTriangle> mapping_triangles(const Control& control) {
  std::vector<MappingTriangle> t(control.mesh.triangle_count());
  parallel_for(t.size(), 4096, [&](const IndexRange& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      t[i] = mapping_triangle(control, static_cast<TriangleIndex>(i));
    }
  });
  return t;
}

}  // namespace dermis
