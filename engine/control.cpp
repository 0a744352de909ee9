#include "engine/control.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>

#include "formats/checksum.hpp"
#include "formats/error.hpp"
#include "kernels/mesh_stats.hpp"

namespace dermis {

namespace {
// Height of one search slice, in triangle widths (measured on the dragon and igea: 2 balances
// build time against candidates per vertex; 1 builds twice as long, 4 maps 40 % slower).
constexpr double kSliceHeight = 2.0;
}  // namespace

void validate_mesh(const TriangleMesh& m, const std::string& name) {
  const std::size_t nv = m.vertex_count();
  for (std::size_t i = 0; i < m.triangles.size(); ++i)
    if (m.triangles[i] >= nv)
      throw InputError(name, "", "triangle " + std::to_string(i / 3) + " refers to vertex " + std::to_string(m.triangles[i]) +
                                     " of " + std::to_string(nv));
  for (float x : m.xyz)
    if (!std::isfinite(x)) throw InputError(name, "", "non-finite vertex coordinate");
}

ControlFingerprint fingerprint_of(const TriangleMesh& m) {
  ControlFingerprint f;
  f.vertices = m.vertex_count();
  f.triangles = m.triangle_count();
  f.face_hash = fnv1a64(m.triangles.data(), m.triangles.size() * sizeof(VertexIndex));
  return f;
}

Control prepare_control(const TriangleMesh& base, int levels, NormalWeighting weighting) {
  Control c;
  c.base_mean_edge = mean_edge_length(base.xyz, base.triangles);
  c.mesh = loop_subdivide(base, levels);
  c.levels = levels;
  c.weighting = weighting;
  c.normals.resize(c.mesh.xyz.size());
  vertex_normals(c.mesh.xyz, c.mesh.triangles, weighting, c.normals);
  c.fingerprint = fingerprint_of(c.mesh);
  c.diagonal = bounding_box(c.mesh.xyz).diagonal();
  c.mean_edge = mean_edge_length(c.mesh.xyz, c.mesh.triangles);
  double area = 0;
  for (std::size_t t = 0; t < c.mesh.triangle_count(); ++t) {
    const VertexIndex* f = &c.mesh.triangles[3 * t];
    const Vec3 a = load3(c.mesh.xyz.data(), f[0]);
    area += 0.5 * norm(cross(load3(c.mesh.xyz.data(), f[1]) - a, load3(c.mesh.xyz.data(), f[2]) - a));
  }
  c.size = std::sqrt(area);
  return c;
}

void MappingStats::merge(const MappingStats& o) {
  vertices += o.vertices;
  mapped += o.mapped;
  inside += o.inside;
  candidates += o.candidates;
  retried += o.retried;
  max_error = std::max(max_error, o.max_error);
  sum_error += o.sum_error;
  max_error_thesis = std::max(max_error_thesis, o.max_error_thesis);
  max_error_exact = std::max(max_error_exact, o.max_error_exact);
  sum_error_thesis += o.sum_error_thesis;
}

std::vector<MappingTriangle> mapping_triangles(const Control& control) {
  const TriangleMesh& m = control.mesh;
  std::vector<MappingTriangle> t(m.triangle_count());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, t.size(), 4096), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      const VertexIndex* f = m.triangles.data() + 3 * i;
      t[i] = make_mapping_triangle(load3(m.xyz.data(), f[0]), load3(m.xyz.data(), f[1]), load3(m.xyz.data(), f[2]),
                                   load3(control.normals.data(), f[0]), load3(control.normals.data(), f[1]),
                                   load3(control.normals.data(), f[2]));
    }
  });
  return t;
}

CandidateGrid build_candidate_grid(const Control& control, const std::vector<MappingTriangle>& triangles_,
                                   double expansion, const HeuristicSettings& heuristics) {
  // The grid lists each triangle under the cells of its search boxes: its expanded box clipped
  // to where heuristic 2 can pass, in height slices about as tall as the triangle is wide
  // (kernels/mapping.hpp: accepted_region_boxes). Candidates are still tested against the full
  // expanded box, so the chosen mapping is the exhaustive search's.
  std::vector<Box3> expanded = expanded_triangle_boxes(control.mesh.xyz, control.mesh.triangles, expansion);
  const std::size_t nt = expanded.size();
  constexpr int kMaxSlices = 8;
  const auto slices_of = [&](std::size_t i, Box3* out) {
    const MappingTriangle& t = triangles_[i];
    const double width = std::max({norm(load3(t.e1)), norm(load3(t.e2)), 1e-30});
    const Box3& b = expanded[i];
    const double tall = std::max({double(b.hi[0]) - b.lo[0], double(b.hi[1]) - b.lo[1], double(b.hi[2]) - b.lo[2]});
    const int k = std::clamp(static_cast<int>(std::ceil(tall / (kSliceHeight * width))), 1, kMaxSlices);
    return accepted_region_boxes(t, b, heuristics.alpha, heuristics.beta, k, out);
  };
  std::vector<std::uint32_t> offsets(nt + 1, 0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nt, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
    Box3 tmp[kMaxSlices];
    for (std::size_t i = r.begin(); i < r.end(); ++i) offsets[i + 1] = static_cast<std::uint32_t>(slices_of(i, tmp));
  });
  for (std::size_t i = 0; i < nt; ++i) offsets[i + 1] += offsets[i];
  std::vector<Box3> search(offsets[nt]);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nt, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
    Box3 tmp[kMaxSlices];
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      const int n = slices_of(i, tmp);
      std::copy(tmp, tmp + n, search.begin() + offsets[i]);
    }
  });
  return CandidateGrid::build(std::move(expanded), search, offsets);
}

struct Mapper::Level {
  double expansion = 0;
  mutable std::once_flag once;
  mutable std::unique_ptr<CandidateGrid> grid;
};

Mapper::Mapper(const Control& control, const MappingSettings& settings)
    : control_(control), settings_(settings), triangles_(mapping_triangles(control)) {
  for (int k = 0; k <= std::max(0, settings.expansion_retries); ++k) {
    levels_.push_back(std::make_unique<Level>());
    levels_.back()->expansion = settings.expansion * double(1 << k);
  }
  grid(0);
}

Mapper::~Mapper() = default;

const CandidateGrid& Mapper::grid(int level) const {
  const Level& l = *levels_[static_cast<std::size_t>(level)];
  std::call_once(l.once, [&] {
    l.grid = std::make_unique<CandidateGrid>(build_candidate_grid(control_, triangles_, l.expansion, settings_.heuristics));
  });
  return *l.grid;
}

std::size_t Mapper::memory_bytes() const {
  std::size_t b = triangles_.size() * sizeof(MappingTriangle);
  for (const auto& l : levels_)
    if (l->grid) b += l->grid->memory_bytes();
  return b;
}

namespace {

// Reconstruction error of a chosen mapping with the other direction, for the report.
void account(const Candidate& c, const MappingTriangle& t, const Vec3& V, Direction chosen, MappingStats* s) {
  Candidate other;
  const Direction o = chosen == Direction::kExact ? Direction::kThesis : Direction::kExact;
  const double e_other = map_point(t, c.triangle, V, o, &other) ? other.error : 0;
  const double e_thesis = chosen == Direction::kThesis ? c.error : e_other;
  const double e_exact = chosen == Direction::kExact ? c.error : e_other;
  s->max_error_thesis = std::max(s->max_error_thesis, e_thesis);
  s->max_error_exact = std::max(s->max_error_exact, e_exact);
  s->sum_error_thesis += e_thesis;
}

inline MappingRecord to_record(const Candidate* best) {
  if (!best) return {kNoTriangle, 0, 0, 0};
  return {best->triangle, static_cast<float>(best->u), static_cast<float>(best->v), static_cast<float>(best->d)};
}

}  // namespace

bool Mapper::map_one(const float* p, int level, Candidate* best, MappingStats* s) const {
  const Vec3 V = load3(p);
  Candidate cand;
  bool have = false;
  grid(level).for_each_candidate(p, [&](TriangleIndex t) {
    ++s->candidates;
    if (!map_point(triangles_[t], t, V, settings_.direction, &cand, &settings_.heuristics)) return;
    if (heuristics_accept(settings_.heuristics, have ? best : nullptr, cand)) {
      *best = cand;
      have = true;
    }
  });
  return have;
}

void Mapper::map(const float* xyz, std::size_t n, MappingRecord* out, MappingStats* stats) const {
  MappingStats s;
  const int levels = static_cast<int>(levels_.size());
  for (std::size_t i = 0; i < n; ++i) {
    const float* p = xyz + 3 * i;
    Candidate best;
    bool have = false;
    int level = 0;
    for (; level < levels && !have; ++level) have = map_one(p, level, &best, &s);
    out[i] = to_record(have ? &best : nullptr);
    ++s.vertices;
    if (have) {
      ++s.mapped;
      s.retried += level > 1;
      s.inside += best.inside;
      s.max_error = std::max(s.max_error, best.error);
      s.sum_error += best.error;
      account(best, triangles_[best.triangle], load3(p), settings_.direction, &s);
    }
  }
  stats->merge(s);
}

void Mapper::map_brute_force(const Control& control, const MappingSettings& settings, const float* xyz, std::size_t n,
                             MappingRecord* out) {
  const std::vector<MappingTriangle> tris = mapping_triangles(control);
  std::vector<Candidate> incumbent(n);
  std::vector<char> have(n, 0);
  for (int level = 0; level <= std::max(0, settings.expansion_retries); ++level) {
  const std::vector<Box3> boxes =
      expanded_triangle_boxes(control.mesh.xyz, control.mesh.triangles, settings.expansion * double(1 << level));
  std::vector<char> done(have);  // vertices mapped at an earlier level take no part
  // Literal section 4.3.1: bins per triangle, pairs visited triangle by triangle.
  std::vector<std::uint32_t> bin;
  for (std::size_t t = 0; t < tris.size(); ++t) {
    bin.clear();
    for (std::size_t i = 0; i < n; ++i)
      if (!done[i] && boxes[t].contains(xyz + 3 * i)) bin.push_back(static_cast<std::uint32_t>(i));
    for (std::uint32_t i : bin) {
      Candidate c;
      if (!map_point(tris[t], static_cast<TriangleIndex>(t), load3(xyz + 3 * std::size_t(i)), settings.direction, &c)) continue;
      if (heuristics_accept(settings.heuristics, have[i] ? &incumbent[i] : nullptr, c)) {
        incumbent[i] = c;
        have[i] = 1;
      }
    }
  }
  }
  for (std::size_t i = 0; i < n; ++i) out[i] = to_record(have[i] ? &incumbent[i] : nullptr);
}

}  // namespace dermis
