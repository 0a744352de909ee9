// Records of a skin coded through Draco: the capture control rebuilt from the chunk, walks.
#include "engine/skin/mesh_records.hpp"

#include <algorithm>

#include <tbb/parallel_for.h>
#include <cmath>
#include <cstring>

#include "formats/error.hpp"
#include "engine/skin/mapping.hpp"
#include "formats/skin_mesh.hpp"
#include "formats/skin_positions.hpp"

namespace dermis {

namespace {
// The face list renumbered by first use, and the old vertex of each new one.
TriangleMesh renumbered(const TriangleMesh& m, std::vector<VertexIndex>* old_of_new) {
  std::vector<VertexIndex> label(m.vertex_count(), kNoTriangle);
  TriangleMesh r;
  r.triangles.resize(m.triangles.size());
  old_of_new->clear();
  for (std::size_t i = 0; i < m.triangles.size(); ++i) {
    VertexIndex& l = label[m.triangles[i]];
    if (l == kNoTriangle) {
      l = static_cast<VertexIndex>(old_of_new->size());
      old_of_new->push_back(m.triangles[i]);
    }
    r.triangles[i] = l;
  }
  return r;
}
}  // namespace

std::vector<float> first_use_positions(const TriangleMesh& control) {
  std::vector<VertexIndex> old;
  renumbered(control, &old);
  std::vector<float> xyz(3 * old.size());
  for (std::size_t i = 0; i < old.size(); ++i)
    for (int k = 0; k < 3; ++k) xyz[3 * i + k] = control.xyz[3 * std::size_t(old[i]) + k];
  return xyz;
}

Control capture_control(Span<const float> xyz, const TriangleMesh& control, int levels, NormalWeighting weighting,
                        const std::string& name) {
  std::vector<VertexIndex> old;
  TriangleMesh m = renumbered(control, &old);
  if (3 * old.size() != xyz.size())
    throw InputError(name, "", "the skin's capture control has " + std::to_string(xyz.size() / 3) + " vertices in its triangles; the control given has " +
                                   std::to_string(old.size()));
  m.xyz.assign(xyz.begin(), xyz.end());
  return prepare_control(m, levels, weighting);
}

MeshRecordResolver::MeshRecordResolver(const Control& capture, double alpha, const HeuristicSettings* exact, bool polish)
    : capture_(capture),
      tris_(mapping_triangles(capture)),
      across_(capture.mesh.triangles.size()),
      alpha_(alpha),
      exact_(exact != nullptr),
      polish_(polish && exact != nullptr) {
  triangle_neighbours(capture.mesh.triangles, across_);
  if (!exact) return;
  heuristics_ = *exact;
  const auto& t = capture.mesh.triangles;
  const std::size_t nv = capture.mesh.vertex_count();
  vt_offset_.assign(nv + 1, 0);
  for (VertexIndex v : t) ++vt_offset_[v + 1];
  for (std::size_t i = 0; i < nv; ++i) vt_offset_[i + 1] += vt_offset_[i];
  vt_.resize(t.size());
  std::vector<std::uint32_t> at(vt_offset_.begin(), vt_offset_.end() - 1);
  for (std::size_t c = 0; c < t.size(); ++c) vt_[at[t[c]]++] = static_cast<std::uint32_t>(c / 3);
  // The seed grid: about two triangles a cell, each cell its lowest triangle.
  const std::size_t nt = t.size() / 3;
  std::vector<float> cen(3 * nt);
  double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
  for (std::size_t f = 0; f < nt; ++f)
    for (int k = 0; k < 3; ++k) {
      const float* x = capture.mesh.xyz.data();
      cen[3 * f + k] = static_cast<float>((double(x[3 * t[3 * f] + k]) + x[3 * t[3 * f + 1] + k] + x[3 * t[3 * f + 2] + k]) / 3);
      lo[k] = std::min(lo[k], double(cen[3 * f + k]));
      hi[k] = std::max(hi[k], double(cen[3 * f + k]));
    }
  if (nt == 0) return;
  double ext[3], vol = 1;
  for (int k = 0; k < 3; ++k) ext[k] = std::max(hi[k] - lo[k], 1e-30), vol *= ext[k];
  double cell = std::cbrt(vol / std::max(1.0, double(nt) / 2.0));
  for (int k = 0; k < 3; ++k) cell = std::max(cell, ext[k] / 4096);
  for (int k = 0; k < 3; ++k) {
    seed_lo_[k] = lo[k];
    seed_dims_[k] = std::max(1, std::min(4096, static_cast<int>(ext[k] / cell) + 1));
  }
  seed_inv_ = 1 / cell;
  seed_cell_.assign(std::size_t(seed_dims_[0]) * seed_dims_[1] * seed_dims_[2], kNoTriangle);
  for (std::size_t f = 0; f < nt; ++f) {
    int c[3];
    for (int k = 0; k < 3; ++k) c[k] = std::clamp(static_cast<int>(std::floor((double(cen[3 * f + k]) - seed_lo_[k]) * seed_inv_)), 0, seed_dims_[k] - 1);
    TriangleIndex& x = seed_cell_[(std::size_t(c[2]) * seed_dims_[1] + c[1]) * seed_dims_[0] + c[0]];
    if (x == kNoTriangle) x = static_cast<TriangleIndex>(f);
  }
}

TriangleIndex MeshRecordResolver::seed(const float* V) const {
  if (seed_cell_.empty()) return 0;
  int c[3];
  for (int k = 0; k < 3; ++k) c[k] = std::clamp(static_cast<int>(std::floor((double(V[k]) - seed_lo_[k]) * seed_inv_)), 0, seed_dims_[k] - 1);
  for (int r = 0; r <= 3; ++r)
    for (int z = c[2] - r; z <= c[2] + r; ++z)
      for (int y = c[1] - r; y <= c[1] + r; ++y)
        for (int x = c[0] - r; x <= c[0] + r; ++x) {
          if (std::max({std::abs(x - c[0]), std::abs(y - c[1]), std::abs(z - c[2])}) != r) continue;  // the shell
          if (x < 0 || y < 0 || z < 0 || x >= seed_dims_[0] || y >= seed_dims_[1] || z >= seed_dims_[2]) continue;
          const TriangleIndex t = seed_cell_[(std::size_t(z) * seed_dims_[1] + y) * seed_dims_[0] + x];
          if (t != kNoTriangle) return t;
        }
  return 0;
}

namespace {
// Each vertex's neighbours in the scan's triangles (CSR), for where its walk starts: the
// triangle of its latest mapped neighbour before it, or else the previous mapped vertex's.
struct WalkStarts {
  std::vector<std::uint32_t> offset, nb;
  WalkStarts(std::size_t n, Span<const VertexIndex> tris) : offset(n + 1, 0) {
    for (VertexIndex v : tris) offset[v + 1] += 2;
    for (std::size_t i = 0; i < n; ++i) offset[i + 1] += offset[i];
    nb.resize(offset[n]);
    std::vector<std::uint32_t> fill(offset.begin(), offset.end() - 1);
    for (std::size_t i = 0; i + 2 < tris.size(); i += 3)
      for (int k = 0; k < 3; ++k) {
        const VertexIndex a = tris[i + k];
        nb[fill[a]++] = tris[i + (k + 1) % 3];
        nb[fill[a]++] = tris[i + (k + 2) % 3];
      }
  }
  // Neighbours from `lo` on only (the vertex's block).
  TriangleIndex start(std::uint32_t v, const std::vector<MappingRecord>& r, TriangleIndex prev, std::uint32_t lo = 0) const {
    std::uint32_t best = ~0u;
    for (std::uint32_t j = offset[v]; j < offset[v + 1]; ++j) {
      const std::uint32_t w = nb[j];
      if (w < v && w >= lo && r[w].triangle != kNoTriangle && (best == ~0u || w > best)) best = w;
    }
    return best == ~0u ? prev : r[best].triangle;
  }
};

// A 2.2 walk's start: the triangle of the vertex's latest mapped neighbour before it in its
// block, else the seed grid's.
TriangleIndex start_2_2(const MeshRecordResolver& res, const WalkStarts& starts, std::uint32_t v, const std::vector<MappingRecord>& r,
                        std::uint32_t lo, const float* V) {
  const TriangleIndex t = starts.start(v, r, kNoTriangle, lo);
  return t != kNoTriangle ? t : res.seed(V);
}
}  // namespace

MappingRecord MeshRecordResolver::record_of(const Candidate& c, const float* V) const {
  if (polish_) {
    double error;
    bool moved;
    return polished_record(capture_, c, V, &error, &moved);
  }
  return {c.triangle, static_cast<float>(c.u), static_cast<float>(c.v), static_cast<float>(c.d)};
}

bool MeshRecordResolver::walk(const float* V, TriangleIndex start, MappingRecord* out) const {
  Candidate c;
  double score = 0;
  if (start >= tris_.size() || !walk_to_point(tris_, across_, start, Vec3{V[0], V[1], V[2]}, kMeshWalkSteps, &c, &score) || score < alpha_)
    return false;
  if (exact_) {
    // The capture's choice among the triangles around the walk's.
    TriangleIndex near[64];
    int n = 0;
    const VertexIndex* k = capture_.mesh.triangles.data() + 3 * std::size_t(c.triangle);
    for (int j = 0; j < 3; ++j)
      for (std::uint32_t x = vt_offset_[k[j]]; x < vt_offset_[k[j] + 1] && n < 64; ++x) near[n++] = vt_[x];
    std::sort(near, near + n);
    n = static_cast<int>(std::unique(near, near + n) - near);
    Candidate best, cand;
    bool have = false;
    const Vec3 P{V[0], V[1], V[2]};
    for (int j = 0; j < n; ++j) {
      if (!map_point(tris_[near[j]], near[j], P, Direction::kExact, &cand, &heuristics_)) continue;
      if (heuristics_accept(heuristics_, have ? &best : nullptr, cand)) best = cand, have = true;
    }
    if (have) c = best;
  }
  *out = record_of(c, V);
  return true;
}

bool MeshRecordResolver::map(const float* V, TriangleIndex t, MappingRecord* out) const {
  Candidate c;
  if (t >= tris_.size() || !map_point(tris_[t], t, Vec3{V[0], V[1], V[2]}, Direction::kExact, &c)) return false;
  *out = record_of(c, V);
  return true;
}

std::vector<MappingRecord> MeshRecordResolver::resolve(const SkinChunk& chunk, const std::string& name) const {
  const std::size_t n = chunk.mesh_xyz.size() / 3, block_n = block(n), blocks = (n + block_n - 1) / block_n;
  std::vector<MappingRecord> r(n, MappingRecord{kNoTriangle, 0, 0, 0});
  const WalkStarts starts(n, chunk.triangles);
  const auto& esc = chunk.mesh_escapes;
  std::vector<std::string> failed(blocks);
  tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
    const std::size_t lo = b * block_n, hi = std::min(n, lo + block_n);
    std::size_t e = static_cast<std::size_t>(
        std::lower_bound(esc.begin(), esc.end(), lo, [](const MeshEscape& x, std::size_t v) { return x.vertex < v; }) - esc.begin());
    TriangleIndex prev = kNoTriangle;
    for (std::size_t i = lo; i < hi; ++i) {
      const float* V = chunk.mesh_xyz.data() + 3 * i;
      const MeshEscape* x = e < esc.size() && esc[e].vertex == i ? &esc[e++] : nullptr;
      bool ok = true;
      if (x && x->kind == MeshEscape::kUnmapped) continue;
      if (x && x->kind == MeshEscape::kExact)
        r[i] = {x->triangle, x->u, x->v, x->d};
      else if (x)
        ok = map(V, x->triangle, &r[i]);
      else
        ok = walk(V, exact_ ? start_2_2(*this, starts, static_cast<std::uint32_t>(i), r, static_cast<std::uint32_t>(lo), V)
                            : starts.start(static_cast<std::uint32_t>(i), r, prev), &r[i]);
      if (!ok) {
        failed[b] = "vertex " + std::to_string(i) + (x ? " cannot be mapped on its escape's triangle " + std::to_string(x->triangle)
                                                       : " maps on no control triangle near the previous vertex's") +
                    " (a corrupted skin, or a build that maps differently)";
        return;
      }
      prev = r[i].triangle;
    }
  });
  for (const std::string& f : failed)
    if (!f.empty()) throw InputError(name, at_byte(chunk.at), "the MESH chunk: " + f);
  return r;
}

}  // namespace dermis

namespace dermis {


static bool bound_alike(Span<const VertexIndex> tris, const MappingRecord& a, const MappingRecord& b, double tolerance) {
  if (a.triangle == b.triangle) return true;
  if (!(std::fabs(double(a.d) - double(b.d)) <= 0.02 * std::fabs(double(b.d)) + tolerance)) return false;
  const VertexIndex* x = tris.data() + 3 * std::size_t(a.triangle);
  const VertexIndex* y = tris.data() + 3 * std::size_t(b.triangle);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (x[i] == y[j]) return true;
  return false;
}

namespace {
// The skin's vertices from a Draco round trip: the decoded points in order, a point of a vertex
// seen before a link; the faces renumbered so. False when Draco left out a vertex.
bool draco_order(const DracoRoundTrip& rt, std::size_t nv, std::vector<std::uint32_t>* old_of_new, std::vector<std::uint32_t>* point_of_new,
                 std::vector<std::pair<std::uint32_t, std::uint32_t>>* links, std::vector<VertexIndex>* faces) {
  const std::size_t np = rt.input_of_point.size();
  std::vector<std::uint32_t> first_point(nv, ~0u);
  old_of_new->clear();
  point_of_new->clear();
  links->clear();
  old_of_new->reserve(nv);
  point_of_new->reserve(nv);
  for (std::uint32_t q = 0; q < np; ++q) {
    const std::uint32_t o = rt.input_of_point[q];
    if (first_point[o] != ~0u) {
      links->push_back({q, first_point[o]});
      continue;
    }
    first_point[o] = q;
    old_of_new->push_back(o);
    point_of_new->push_back(q);
  }
  if (old_of_new->size() != nv) return false;
  faces->resize(rt.faces.size());
  std::vector<std::uint32_t> new_of_old_v(nv);
  for (std::uint32_t k = 0; k < nv; ++k) new_of_old_v[(*old_of_new)[k]] = k;
  for (std::size_t i = 0; i < faces->size(); ++i) (*faces)[i] = new_of_old_v[rt.input_of_point[rt.faces[i]]];
  return true;
}

bool same_record(const MappingRecord& a, const MappingRecord& b) {
  return a.triangle == b.triangle && std::memcmp(&a.u, &b.u, 4) == 0 && std::memcmp(&a.v, &b.v, 4) == 0 && std::memcmp(&a.d, &b.d, 4) == 0;
}
}  // namespace

bool encode_position_skin(const Control& capture, Span<const float> control_xyz, const HeuristicSettings& heuristics, Span<const float> xyz,
                          Span<const VertexIndex> triangles, Span<const MappingRecord> records, bool reorder, double tolerance,
                          const float origin[3], int zstd_level, PositionSkinEncoding* out, std::vector<std::uint32_t>* new_of_old,
                          bool control_reference) {
  const std::size_t nv = xyz.size() / 3;
  std::vector<std::uint32_t> old_of_new, point_of_new;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> links;
  std::vector<VertexIndex> faces;
  DracoRoundTrip rt;
  if (reorder) {
    // Draco codes the connectivity alone: every position 0 on a one-step grid.
    const std::vector<float> zeros(xyz.size(), 0.0f);
    const float zero[3] = {0, 0, 0};
    if (!draco_round_trip(zeros, triangles, 1.0, zero, &rt) || !draco_order(rt, nv, &old_of_new, &point_of_new, &links, &faces)) {
      out->fallback = "Draco could not code the scan's triangles or give them back whole";
      return false;
    }
  } else {
    old_of_new.resize(nv);
    for (std::uint32_t k = 0; k < nv; ++k) old_of_new[k] = k;
    faces.assign(triangles.begin(), triangles.end());
  }
  // The positions: exact, or on the tolerance's cube grid (as the decoder computes them).
  const double step = tolerance > 0 ? 2 * tolerance / std::sqrt(3.0) * kMeshGridShare : 0;
  out->step = step;
  std::vector<float> V(3 * nv);
  std::vector<std::int64_t> q(3 * nv);
  for (std::size_t k = 0; k < nv; ++k)
    for (int j = 0; j < 3; ++j) {
      const float x = xyz[3 * std::size_t(old_of_new[k]) + j];
      if (step > 0) {
        const double g = std::nearbyint((double(x) - origin[j]) / step);
        if (!(g >= 0 && g <= double(kMaxPositionGrid))) {
          out->fallback = "a position beyond the grid's 2^30 steps";
          return false;
        }
        q[3 * k + j] = std::int64_t(g);
        V[3 * k + j] = grid_position(origin[j], step, q[3 * k + j]);
      } else {
        V[3 * k + j] = x;
        q[3 * k + j] = ordered_bits(x);
      }
    }
  const auto error_of = [&](const MappingRecord& r, std::uint32_t o) {
    float back[3];
    reconstruct_points(capture.mesh.xyz, capture.normals, capture.mesh.triangles, Span<const MappingRecord>(&r, 1), Direction::kExact,
                       Span<float>(back, 3));
    const double x = double(back[0]) - xyz[3 * o], y = double(back[1]) - xyz[3 * o + 1], z = double(back[2]) - xyz[3 * o + 2];
    return std::sqrt(x * x + y * y + z * z);
  };
  // A decoder's record stands for the capture's: bit for bit (lossless), or (on a grid) on the
  // captured triangle and rebuilding within the tolerance. (2.1's looser rule, a triangle bound
  // alike, let an edited control's rebuild stray up to 1e-4 of the diagonal from the lossless
  // skin's on ict_face_identity000, where the captured triangle keeps it within the grid's error.)
  const auto stands = [&](const MappingRecord& r, const MappingRecord& want, std::uint32_t o, double* e) {
    if (step == 0) return same_record(r, want);
    if (r.triangle != want.triangle) return false;
    *e = error_of(r, o);
    return *e <= tolerance;
  };
  const MeshRecordResolver resolver(capture, heuristics.alpha, &heuristics, step == 0);
  const WalkStarts starts(nv, faces);
  std::vector<MappingRecord> done(nv, MappingRecord{kNoTriangle, 0, 0, 0});
  // The decoder's blocks, in parallel: each its escapes and counts, merged in order.
  const std::size_t block_n = resolver.block(nv), blocks = (nv + block_n - 1) / block_n;
  struct Block {
    std::vector<MeshEscape> escapes;
    std::uint64_t triangle = 0, exact = 0, unmapped = 0;
    double max_error = 0;
  };
  std::vector<Block> per(blocks);
  tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
  Block& mine = per[b];
  std::vector<MeshEscape>& escapes = mine.escapes;
  const std::uint32_t lo = static_cast<std::uint32_t>(b * block_n), hi = static_cast<std::uint32_t>(std::min<std::size_t>(nv, lo + block_n));
  for (std::uint32_t k = lo; k < hi; ++k) {
    const MappingRecord& want = records[old_of_new[k]];
    const float* p = V.data() + 3 * std::size_t(k);
    if (want.triangle == kNoTriangle) {
      escapes.push_back({k, MeshEscape::kUnmapped});
      ++mine.unmapped;
      continue;
    }
    const std::uint32_t o = old_of_new[k];
    MappingRecord r;
    double e = 0;
    if (!resolver.walk(p, start_2_2(resolver, starts, k, done, lo, p), &r) || !stands(r, want, o, &e)) {
      MeshEscape x{k, MeshEscape::kTriangle, want.triangle};
      if (!resolver.map(p, want.triangle, &r) || !stands(r, want, o, &e)) {
        x.kind = MeshEscape::kExact;
        x.u = want.u, x.v = want.v, x.d = want.d;
        r = want;
        e = step > 0 ? error_of(r, o) : 0.0;
        ++mine.exact;
      } else {
        ++mine.triangle;
      }
      escapes.push_back(x);
    }
    mine.max_error = std::max(mine.max_error, e);
    done[k] = r;
  }
  });
  std::vector<MeshEscape> escapes;
  for (const Block& b : per) {
    escapes.insert(escapes.end(), b.escapes.begin(), b.escapes.end());
    out->escapes_triangle += b.triangle;
    out->escapes_exact += b.exact;
    out->unmapped += b.unmapped;
    out->max_error = std::max(out->max_error, b.max_error);
  }
  if (out->escapes_triangle + out->escapes_exact > nv / 10) {
    out->fallback = "more than a tenth of the vertices (" + std::to_string(out->escapes_triangle + out->escapes_exact) +
                    ") would store their triangle or record";
    return false;
  }
  out->links = links.size();
  if (reorder) {
    new_of_old->assign(nv, 0);
    for (std::uint32_t k = 0; k < nv; ++k) (*new_of_old)[old_of_new[k]] = k;
  }
  out->chunk = encode_positions_chunk(control_xyz, faces, reorder ? &rt.bytes : nullptr, links, q, step > 0 ? origin : nullptr, escapes, zstd_level, &out->coded, control_reference);
  return true;
}

bool encode_mesh_skin(const TriangleMesh& base, int levels, NormalWeighting weighting, double alpha, Span<const float> xyz,
                      Span<const VertexIndex> triangles, Span<const MappingRecord> records, double tolerance, const float origin[3],
                      int zstd_level, MeshSkinEncoding* out, std::vector<std::uint32_t>* new_of_old, bool control_reference) {
  const std::size_t nv = xyz.size() / 3;
  DracoRoundTrip rt;
  const double step = 2 * tolerance / std::sqrt(3.0) * kMeshGridShare;
  if (!draco_round_trip(xyz, triangles, step, origin, &rt)) {
    out->fallback = "Draco could not code the scan or give it back whole";
    return false;
  }
  const std::vector<float> control_xyz = first_use_positions(base);
  const Control cap = capture_control(control_xyz, base, levels, weighting, "");
  const MeshRecordResolver resolver(cap, alpha);
  std::vector<std::uint32_t> old_of_new, point_of_new;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> links;
  std::vector<VertexIndex> faces;
  if (!draco_order(rt, nv, &old_of_new, &point_of_new, &links, &faces)) {
    out->fallback = "Draco's decoding left out vertices";
    return false;
  }
  const WalkStarts starts(nv, faces);
  std::vector<MappingRecord> done(nv, MappingRecord{kNoTriangle, 0, 0, 0});
  std::vector<MeshEscape> escapes;
  TriangleIndex prev = kNoTriangle;
  const auto error_of = [&](const MappingRecord& r, std::uint32_t o) {
    float back[3];
    reconstruct_points(cap.mesh.xyz, cap.normals, cap.mesh.triangles, Span<const MappingRecord>(&r, 1), Direction::kExact, Span<float>(back, 3));
    const double x = double(back[0]) - xyz[3 * o], y = double(back[1]) - xyz[3 * o + 1], z = double(back[2]) - xyz[3 * o + 2];
    return std::sqrt(x * x + y * y + z * z);
  };
  for (std::uint32_t k = 0; k < nv; ++k) {
    const std::uint32_t o = old_of_new[k];
    const MappingRecord& want = records[o];
    const float* V = rt.xyz.data() + 3 * std::size_t(point_of_new[k]);
    if (want.triangle == kNoTriangle) {
      escapes.push_back({k, MeshEscape::kUnmapped});
      ++out->unmapped;
      continue;
    }
    MappingRecord r;
    double e = HUGE_VAL;
    // The walk's record stands for the capture's when it is on the same triangle, or on one
    // sharing a corner with it at the same height (within 2 % of |d| and the tolerance; measured: 23 % of the
    // ICT face's vertices, strongly edited, rebuild within 3.3e-4 of the diagonal of the
    // capture's binding, against 4.6e-3 when any triangle within 2 |d| stood): on an
    // edited control the two then move alike (the parallel triangles of neighbours meet along
    // their shared edge), where a triangle further away or at another height would not.
    if (resolver.walk(V, starts.start(k, done, prev), &r) && bound_alike(cap.mesh.triangles, r, want, tolerance)) e = error_of(r, o);
    if (!(e <= tolerance)) {
      MeshEscape x{k, MeshEscape::kTriangle, want.triangle};
      if (resolver.map(V, want.triangle, &r)) e = error_of(r, o);
      if (!(e <= tolerance)) {
        x.kind = MeshEscape::kExact;
        x.u = want.u, x.v = want.v, x.d = want.d;
        r = want;
        e = error_of(r, o);
        ++out->escapes_exact;
      } else {
        ++out->escapes_triangle;
      }
      escapes.push_back(x);
    }
    out->max_error = std::max(out->max_error, e);
    prev = r.triangle;
    done[k] = r;
  }
  // A tolerance so fine that most records are stored anyway: the grid's chunks do better.
  if (out->escapes_triangle + out->escapes_exact > nv / 10) {
    out->fallback = "more than a tenth of the vertices (" + std::to_string(out->escapes_triangle + out->escapes_exact) +
                    ") would store their triangle or record";
    return false;
  }
  out->links = links.size();
  new_of_old->assign(nv, 0);
  for (std::uint32_t k = 0; k < nv; ++k) (*new_of_old)[old_of_new[k]] = k;
  out->chunk = encode_mesh_chunk(nv, control_xyz, rt.bytes, links, escapes, zstd_level, control_reference);
  return true;
}

}  // namespace dermis
