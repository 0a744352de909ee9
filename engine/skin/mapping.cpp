// Mapping statistics and the record of one vertex.
#include "engine/skin/mapping.hpp"

#include <algorithm>
#include <cmath>

namespace dermis {

void MappingStats::merge(const MappingStats& o) {
  vertices += o.vertices;
  mapped += o.mapped;
  inside += o.inside;
  candidates += o.candidates;
  retried += o.retried;
  by_fallback += o.by_fallback;
  out_of_range += o.out_of_range;
  polished += o.polished;
  visited += o.visited;
  pruned += o.pruned;
  max_error = std::max(max_error, o.max_error);
  sum_error += o.sum_error;
  max_error_thesis = std::max(max_error_thesis, o.max_error_thesis);
  max_error_exact = std::max(max_error_exact, o.max_error_exact);
  sum_error_thesis += o.sum_error_thesis;
}

// Reconstruction error of a chosen mapping with the other direction, for the report.
namespace {

struct Corners {
  RebuildFrame f;
  Vec3 rebuild(double u, double v, double d) const { return dermis::rebuild(f, u, v, d, Direction::kExact); }
};

// Distance from a rebuilt point to p once stored as float (what the rebuilt mesh holds), and in double.
struct Miss {
  double stored = 0, exact = 0;
  bool operator<(const Miss& o) const { return stored != o.stored ? stored < o.stored : exact < o.exact; }
};
Miss miss(const Vec3& r, const float* p) {
  const Vec3 V = load3(p);
  float f[3];
  store3(f, r);
  return {norm(load3(f) - V), norm(r - V)};
}

}  // namespace

MappingRecord polished_record(const Control& control, const Candidate& best, const float* p, double* error, bool* moved,
                              FrameCache* cache) {
  const auto frame = [&] {
    const VertexIndex* t = control.mesh.triangles.data() + 3 * std::size_t(best.triangle);
    const float* X = control.mesh.xyz.data();
    const float* N = control.normals.data();
    return rebuild_frame(load3(X, t[0]), load3(X, t[1]), load3(X, t[2]), load3(N, t[0]), load3(N, t[1]), load3(N, t[2]));
  };
  if (cache && cache->triangle != best.triangle) {
    cache->frame = frame();
    cache->triangle = best.triangle;
  }
  const Corners k{cache ? cache->frame : frame()};
  const auto record = [&](double u, double v, double d) {
    return MappingRecord{best.triangle, static_cast<float>(u), static_cast<float>(v), static_cast<float>(d)};
  };
  const auto miss_of = [&](const MappingRecord& r) { return miss(k.rebuild(r.u, r.v, r.d), p); };
  MappingRecord rec = record(best.u, best.v, best.d);
  Miss m = miss_of(rec);
  *moved = false;
  if (m.stored == 0) {
    *error = 0;
    return rec;
  }
  // Newton on (u, v, d) in double: the mapping was solved on the float triangle data.
  const Vec3 V = load3(p);
  double x[3] = {best.u, best.v, best.d};
  const double scale = std::max({norm(k.f.b - k.f.a), norm(k.f.c - k.f.a), 1e-30});
  for (int it = 0; it < 3; ++it) {
    const Vec3 R = k.rebuild(x[0], x[1], x[2]);
    const Vec3 r = V - R;
    if (norm(r) <= 1e-15 * (scale + std::fabs(x[2]))) break;
    const double h[3] = {1e-7, 1e-7, 1e-7 * scale};
    Vec3 J[3];
    for (int j = 0; j < 3; ++j) {
      double y[3] = {x[0], x[1], x[2]};
      y[j] += h[j];
      J[j] = (k.rebuild(y[0], y[1], y[2]) - R) * (1.0 / h[j]);
    }
    const double det = dot(J[0], cross(J[1], J[2]));
    if (!(std::fabs(det) > 0) || !std::isfinite(det)) break;
    x[0] += dot(r, cross(J[1], J[2])) / det;
    x[1] += dot(J[0], cross(r, J[2])) / det;
    x[2] += dot(J[0], cross(J[1], r)) / det;
  }
  MappingRecord cand = record(x[0], x[1], x[2]);
  Miss cm = miss_of(cand);
  if (cm < m) rec = cand, m = cm;
  // Then the floats around it: for each (u, v) a step or two away, the d nearest the vertex (the
  // rebuild is P(u, v) + d D(u, v), D a unit vector) and its neighbouring floats.
  const auto step = [](float f, int n) {
    for (; n > 0; --n) f = std::nextafter(f, std::numeric_limits<float>::infinity());
    for (; n < 0; ++n) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
    return f;
  };
  const auto around = [&](int reach) {
    const MappingRecord at = rec;
    for (int du = -reach; du <= reach && m.stored > 0; ++du)
      for (int dv = -reach; dv <= reach && m.stored > 0; ++dv) {
        MappingRecord c = at;
        c.u = step(at.u, du);
        c.v = step(at.v, dv);
        const Vec3 P = k.rebuild(c.u, c.v, 0), D = k.rebuild(c.u, c.v, 1) - P;
        const float d0 = static_cast<float>(dot(V - P, D));
        for (int dd = -1; dd <= 1; ++dd) {
          c.d = step(d0, dd);
          const Miss mm = miss_of(c);
          if (mm < m) rec = c, m = mm;
        }
      }
  };
  around(2);
  // A miss of more than 1e-10 of the control's size (a coordinate whose float spacing is coarser
  // than the in-plane steps of u and v): a wider search, which finds the exact floats for all
  // but a few vertices in a million (measured on the facefuns faces: 3 of 60,541 need it).
  if (m.stored > 1e-10 * control.diagonal) around(12);
  *moved = true;
  *error = m.stored;  // what the rebuilt mesh holds
  return rec;
}

void record_mapping(const Control& control, const Candidate* best, const MappingTriangle* t, const float* p,
                    Direction chosen, bool retried, MappingStats* s, MappingRecord* out, FrameCache* cache) {
  ++s->vertices;
  if (!best) {
    *out = {kNoTriangle, 0, 0, 0};
    return;
  }
  double error = best->error;
  if (chosen == Direction::kExact) {
    bool moved = false;
    *out = polished_record(control, *best, p, &error, &moved, cache);
    s->polished += moved;
  } else {
    *out = {best->triangle, static_cast<float>(best->u), static_cast<float>(best->v), static_cast<float>(best->d)};
  }
  ++s->mapped;
  s->retried += retried;
  s->inside += best->inside;
  s->max_error = std::max(s->max_error, error);
  s->sum_error += error;
  const Direction o = chosen == Direction::kExact ? Direction::kThesis : Direction::kExact;
  const double e_other = rebuild_distance(*t, load3(p), best->u, best->v, best->d, o);
  const double e_thesis = chosen == Direction::kThesis ? error : e_other;
  const double e_exact = chosen == Direction::kExact ? error : e_other;
  s->max_error_thesis = std::max(s->max_error_thesis, e_thesis);
  s->max_error_exact = std::max(s->max_error_exact, e_exact);
  s->sum_error_thesis += e_thesis;
}

}  // namespace dermis
