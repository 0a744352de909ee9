// Point-to-surface mapping (eq. 4.1-4.5), heuristics, region boxes and cones.
#include "kernels/mapping.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace dermis {

const char* to_string(Direction d) { return d == Direction::kExact ? "exact" : "thesis"; }  // the names --direction takes

namespace {
inline Vec3 ld(const float* p) { return {p[0], p[1], p[2]}; }
inline void st(float* p, const Vec3& v) { store3(p, v); }
}  // namespace

MappingTriangle make_mapping_triangle(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& na,
                                      const Vec3& nb, const Vec3& nc, double min_normal_dot) {
  MappingTriangle t{};
  const Vec3 e1 = b - a, e2 = c - a;
  const Vec3 n = normalized(cross(e1, e2));
  st(t.a, a); st(t.e1, e1); st(t.e2, e2); st(t.n, n);
  st(t.na, na); st(t.dnb, nb - na); st(t.dnc, nc - na);
  const double ka = dot(na, n), kb = dot(nb, n), kc = dot(nc, n);
  t.usable = (dot(n, n) > 0 && ka > min_normal_dot && kb > min_normal_dot && kc > min_normal_dot) ? 1u : 0u;
  if (t.usable) {
    const Vec3 ma = na * (1.0 / ka), mb = nb * (1.0 / kb), mc = nc * (1.0 / kc);
    st(t.ma, ma); st(t.db, mb - ma); st(t.dc, mc - ma);
  }
  return t;
}

bool map_point(const MappingTriangle& t, TriangleIndex id, const Vec3& V, Direction direction, Candidate* out,
               const HeuristicSettings* range) {
  if (!t.usable) return false;
  const Vec3 a = ld(t.a), n = ld(t.n), ma = ld(t.ma), db = ld(t.db), dc = ld(t.dc);
  const Vec3 w0 = V - a;
  const double h = dot(w0, n);  // height of V above the plane of ABC
  // Parallel triangle A'B'C' at height h: A' = A + h mA, B' = B + h mB, C' = C + h mC.
  const Vec3 e1 = ld(t.e1) + db * h, e2 = ld(t.e2) + dc * h, w = w0 - ma * h;
  const double den = dot(cross(e1, e2), n);
  if (!(den > 0)) return false;  // degenerate or flipped parallel triangle
  const double un = dot(cross(w, e2), n), vn = dot(cross(e1, w), n);
  if (range) {  // heuristic 2 on the numerators (den > 0), before anything else is computed
    const double lo = range->alpha * den, hi = range->beta * den, sn = un + vn;
    if (un < lo || un > hi || vn < lo || vn > hi || sn < lo || sn > hi) {
      // Recheck after the division so the decision is exactly the one on (u, v).
      const double u = un / den, v = vn / den;
      if (u < range->alpha || u > range->beta || v < range->alpha || v > range->beta || u + v < range->alpha ||
          u + v > range->beta)
        return false;
    }
  }
  const double u = un / den, v = vn / den;
  const Vec3 P = a + ld(t.e1) * u + ld(t.e2) * v;
  const Vec3 M = ma + db * u + dc * v;  // V - P = h M exactly
  const double d = h * norm(M);
  Vec3 rebuilt;
  if (direction == Direction::kExact) {
    rebuilt = P + M * h;
  } else {
    const Vec3 np = ld(t.na) + ld(t.dnb) * u + ld(t.dnc) * v;
    const double len = norm(np);
    if (!(len > 0)) return false;
    rebuilt = P + np * (d / len);
  }
  out->triangle = id;
  out->u = u;
  out->v = v;
  out->d = d;
  out->error = norm(V - rebuilt);
  out->inside = u >= 0 && v >= 0 && u <= 1 && v <= 1 && u + v <= 1;
  return true;
}

RangeFilter make_range_filter(const MappingTriangle& t, double alpha, double beta) {
  RangeFilter f;
  std::copy_n(t.a, 3, f.a);
  std::copy_n(t.n, 3, f.n);
  const float inf = std::numeric_limits<float>::infinity();
  if (!t.usable) {  // passes every point: map_point rejects them
    std::fill_n(f.g1, 3, 0.0f);
    std::fill_n(f.g2, 3, 0.0f);
    std::fill_n(f.c, 3, inf);
    f.g = inf;
    return f;
  }
  const Vec3 n = ld(t.n), e1 = ld(t.e1), e2 = ld(t.e2);
  const double den = dot(cross(e1, e2), n);
  const Vec3 g1 = cross(e2, n) * (1.0 / den), g2 = cross(n, e1) * (1.0 / den), g0 = -(g1 + g2);
  st(f.g1, g1);
  st(f.g2, g2);
  // The in-plane parts of N_i / (N_i . n) at A, B, C, against the unit normal.
  const Vec3 u = normalized(n), ma = ld(t.ma), mb = ma + ld(t.db), mc = ma + ld(t.dc);
  double m = 0;
  for (const Vec3& x : {ma, mb, mc}) m = std::max(m, norm(x - u * dot(x, u)));
  const double L = 1 + 2 * (2 * std::max(0.0, -alpha) + std::max(0.0, beta - 1));
  const double gn[3] = {norm(g0), norm(g1), norm(g2)};
  for (int i = 0; i < 3; ++i) f.c[i] = static_cast<float>(L * m * gn[i] * (1 + 1e-3) + 1e-6 * gn[i]);
  f.g = static_cast<float>(std::max({gn[0], gn[1], gn[2]}));
  if (!(den > 0) || !std::isfinite(f.g) || !std::isfinite(f.c[0] + f.c[1] + f.c[2])) {
    std::fill_n(f.c, 3, inf);
    f.g = inf;
  }
  return f;
}

double rebuild_distance(const MappingTriangle& t, const Vec3& V, double u, double v, double d, Direction direction) {
  const Vec3 P = ld(t.a) + ld(t.e1) * u + ld(t.e2) * v;
  const Vec3 D = direction == Direction::kExact ? ld(t.ma) + ld(t.db) * u + ld(t.dc) * v : ld(t.na) + ld(t.dnb) * u + ld(t.dnc) * v;
  const double len = norm(D);
  if (!(len > 0)) return 0;
  return norm(V - (P + D * (d / len)));
}

bool heuristics_accept(const HeuristicSettings& h, const Candidate* incumbent, const Candidate& s) {
  if (incumbent && incumbent->inside && !s.inside) return false;                 // 1
  const double uv = s.u + s.v;
  if (s.u < h.alpha || s.u > h.beta || s.v < h.alpha || s.v > h.beta || uv < h.alpha || uv > h.beta)
    return false;                                                                // 2
  const double ad = std::fabs(s.d);
  if (ad > h.max_abs_d) return false;                                            // 3
  if (s.error > h.max_error) return false;                                       // 4
  if (incumbent && ad > std::fabs(incumbent->d)) return false;                   // 5
  if (incumbent && s.error > incumbent->error) return false;                     // 6
  return true;                                                                   // 7
}

namespace {
// Bounding box of the accepted region between heights h0 and h1, padded, clipped to `box`.
Box3 region_slice(const MappingTriangle& t, const Box3& box, double alpha, double beta, double h0, double h1) {
  const Vec3 a = ld(t.a);
  const double uv[3][2] = {{alpha, alpha}, {beta - alpha, alpha}, {alpha, beta - alpha}};
  double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                  std::numeric_limits<double>::infinity()};
  double hi[3] = {-lo[0], -lo[0], -lo[0]};
  double scale = 0;
  for (const auto& c : uv) {
    const Vec3 P = a + ld(t.e1) * c[0] + ld(t.e2) * c[1];
    const Vec3 M = ld(t.ma) + ld(t.db) * c[0] + ld(t.dc) * c[1];
    for (double h : {h0, h1}) {
      const Vec3 X = P + M * h;
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], X[k]);
        hi[k] = std::max(hi[k], X[k]);
        scale = std::max(scale, std::fabs(X[k]));
      }
    }
  }
  Box3 out;
  double ext = 0;
  for (int k = 0; k < 3; ++k) ext = std::max(ext, hi[k] - lo[k]);
  for (int k = 0; k < 3; ++k) {
    const double pad = 1e-3 * ext + 1e-6 * scale;
    out.lo[k] = std::max(box.lo[k], static_cast<float>(lo[k] - pad));
    out.hi[k] = std::min(box.hi[k], static_cast<float>(hi[k] + pad));
    if (out.lo[k] > out.hi[k]) return Box3{};
  }
  return out;
}

void height_range(const MappingTriangle& t, const Box3& box, double* hmin, double* hmax) {
  const Vec3 a = ld(t.a), n = ld(t.n);
  *hmin = std::numeric_limits<double>::infinity();
  *hmax = -*hmin;
  for (int k = 0; k < 8; ++k) {
    const Vec3 corner{(k & 1) ? box.hi[0] : box.lo[0], (k & 2) ? box.hi[1] : box.lo[1], (k & 4) ? box.hi[2] : box.lo[2]};
    const double h = dot(corner - a, n);
    *hmin = std::min(*hmin, h);
    *hmax = std::max(*hmax, h);
  }
}
}  // namespace

Box3 accepted_region_box(const MappingTriangle& t, const Box3& box, double alpha, double beta) {
  if (!t.usable || !box.valid()) return Box3{};
  double hmin, hmax;
  height_range(t, box, &hmin, &hmax);
  return region_slice(t, box, alpha, beta, hmin, hmax);
}

int accepted_region_boxes(const MappingTriangle& t, const Box3& box, double alpha, double beta, int slices, Box3* out) {
  if (!t.usable || !box.valid() || slices < 1) return 0;
  double hmin, hmax;
  height_range(t, box, &hmin, &hmax);
  // The region's corners at each slice boundary, computed once (region_slice's values, shared
  // by the two slices a boundary separates).
  constexpr int kMax = 64;
  if (slices > kMax) slices = kMax;
  const Vec3 a = ld(t.a);
  const double uv[3][2] = {{alpha, alpha}, {beta - alpha, alpha}, {alpha, beta - alpha}};
  Vec3 P[3], M[3];
  for (int c = 0; c < 3; ++c) {
    P[c] = a + ld(t.e1) * uv[c][0] + ld(t.e2) * uv[c][1];
    M[c] = ld(t.ma) + ld(t.db) * uv[c][0] + ld(t.dc) * uv[c][1];
  }
  Vec3 X[kMax + 1][3];
  for (int j = 0; j <= slices; ++j) {
    const double h = j == slices ? hmax : hmin + (hmax - hmin) * j / slices;
    for (int c = 0; c < 3; ++c) X[j][c] = P[c] + M[c] * h;
  }
  int n = 0;
  for (int i = 0; i < slices; ++i) {
    double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                    std::numeric_limits<double>::infinity()};
    double hi[3] = {-lo[0], -lo[0], -lo[0]};
    double scale = 0;
    for (int j = i; j <= i + 1; ++j)
      for (int c = 0; c < 3; ++c)
        for (int k = 0; k < 3; ++k) {
          lo[k] = std::min(lo[k], X[j][c][k]);
          hi[k] = std::max(hi[k], X[j][c][k]);
          scale = std::max(scale, std::fabs(X[j][c][k]));
        }
    Box3 b;
    double ext = 0;
    for (int k = 0; k < 3; ++k) ext = std::max(ext, hi[k] - lo[k]);
    bool empty = false;
    for (int k = 0; k < 3; ++k) {
      const double pad = 1e-3 * ext + 1e-6 * scale;
      b.lo[k] = std::max(box.lo[k], static_cast<float>(lo[k] - pad));
      b.hi[k] = std::min(box.hi[k], static_cast<float>(hi[k] + pad));
      empty = empty || b.lo[k] > b.hi[k];
    }
    if (!empty && b.valid()) out[n++] = b;
  }
  return n;
}

RegionCone region_cone(const MappingTriangle* t, std::size_t n, double alpha, double beta) {
  RegionCone cone;
  const double uv[3][2] = {{alpha, alpha}, {beta - alpha, alpha}, {alpha, beta - alpha}};
  double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                  std::numeric_limits<double>::infinity()};
  double hi[3] = {-lo[0], -lo[0], -lo[0]};
  Vec3 sum;
  std::size_t usable = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!t[i].usable) continue;
    ++usable;
    for (const auto& c : uv) {
      const Vec3 P = ld(t[i].a) + ld(t[i].e1) * c[0] + ld(t[i].e2) * c[1];
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], P[k]);
        hi[k] = std::max(hi[k], P[k]);
      }
      const Vec3 M = ld(t[i].ma) + ld(t[i].db) * c[0] + ld(t[i].dc) * c[1];
      const double len = norm(M);
      if (!(len > 0) || !std::isfinite(len)) return cone;  // all
      sum += M * (1.0 / len);
    }
  }
  if (usable == 0) {
    cone.none = true;
    cone.all = false;
    return cone;
  }
  const double sl = norm(sum);
  if (!(sl > 0)) return cone;
  const Vec3 axis = sum * (1.0 / sl);
  double min_cos = 1;
  for (std::size_t i = 0; i < n; ++i) {
    if (!t[i].usable) continue;
    for (const auto& c : uv) {
      const Vec3 M = ld(t[i].ma) + ld(t[i].db) * c[0] + ld(t[i].dc) * c[1];
      min_cos = std::min(min_cos, dot(M, axis) / norm(M));
    }
  }
  // Wider than about 80 degrees bounds nothing useful; the margin covers rounding in the
  // corner values and in map_point's own arithmetic.
  const double theta = std::acos(std::clamp(min_cos, -1.0, 1.0)) + 1e-4;
  if (theta > 1.4) return cone;
  double scale = 0, r2 = 0;
  const Vec3 center{0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])};
  for (std::size_t i = 0; i < n; ++i) {
    if (!t[i].usable) continue;
    for (const auto& c : uv) {
      const Vec3 P = ld(t[i].a) + ld(t[i].e1) * c[0] + ld(t[i].e2) * c[1];
      r2 = std::max(r2, dot(P - center, P - center));
    }
  }
  for (int k = 0; k < 3; ++k) scale = std::max(scale, std::fabs(center[k]));
  const double r = std::sqrt(r2);
  for (int k = 0; k < 3; ++k) {
    cone.center[k] = center[k];
    cone.axis[k] = axis[k];
  }
  cone.radius = r * (1 + 1e-3) + 1e-5 * scale;
  cone.tan_theta = std::tan(theta);
  cone.all = false;
  return cone;
}

RebuildFrame rebuild_frame(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& na, const Vec3& nb, const Vec3& nc) {
  RebuildFrame f{a, b, c, na, nb, nc};
  const Vec3 n = normalized(cross(b - a, c - a));
  f.ka = dot(na, n);
  f.kb = dot(nb, n);
  f.kc = dot(nc, n);
  return f;
}

Vec3 reconstruct_point(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& na, const Vec3& nb,
                       const Vec3& nc, double u, double v, double d, Direction direction) {
  return rebuild(rebuild_frame(a, b, c, na, nb, nc), u, v, d, direction);
}

void reconstruct_points(Span<const float> xyz, Span<const float> normals, Span<const VertexIndex> triangles,
                        Span<const MappingRecord> records, Direction direction, Span<float> out, double d_scale) {
  const float* X = xyz.data();
  const float* N = normals.data();
  // Consecutive records often name one triangle (a scan in its file's order): its frame is kept.
  TriangleIndex last = kNoTriangle;
  RebuildFrame f;
  for (std::size_t i = 0; i < records.size(); ++i) {
    const MappingRecord& r = records[i];
    if (r.triangle == kNoTriangle) continue;
    if (r.triangle != last) {
      const VertexIndex* t = triangles.data() + 3 * std::size_t(r.triangle);
      f = rebuild_frame(load3(X, t[0]), load3(X, t[1]), load3(X, t[2]), load3(N, t[0]), load3(N, t[1]), load3(N, t[2]));
      last = r.triangle;
    }
    store3(out.data() + 3 * i, rebuild(f, r.u, r.v, d_scale * r.d, direction));
  }
}

Box3 region_cone_box(const RegionCone& c, const Box3& box) {
  if (c.none) return Box3{};
  if (c.all || !box.valid()) return box;
  // along = (x - center) . axis over the box: its extreme corners, coordinate by coordinate.
  double a_lo = 0, a_hi = 0, scale = 0;
  for (int k = 0; k < 3; ++k) {
    const double l = (double(box.lo[k]) - c.center[k]) * c.axis[k], h = (double(box.hi[k]) - c.center[k]) * c.axis[k];
    a_lo += std::min(l, h);
    a_hi += std::max(l, h);
    scale = std::max({scale, std::fabs(double(box.lo[k])), std::fabs(double(box.hi[k]))});
  }
  const double reach = std::max(std::fabs(a_lo), std::fabs(a_hi));
  const double radius = c.radius + (reach + c.radius) * c.tan_theta;  // |perp| at most this
  const double pad = 1e-6 * (scale + reach + radius);
  Box3 out;
  for (int k = 0; k < 3; ++k) {
    // x_k = center_k + along * axis_k + perp_k, |perp_k| <= radius * sqrt(1 - axis_k^2).
    const double across = radius * std::sqrt(std::max(0.0, 1.0 - c.axis[k] * c.axis[k]));
    const double lo = c.center[k] + std::min(a_lo * c.axis[k], a_hi * c.axis[k]) - across - pad;
    const double hi = c.center[k] + std::max(a_lo * c.axis[k], a_hi * c.axis[k]) + across + pad;
    out.lo[k] = std::max(box.lo[k], static_cast<float>(lo));
    out.hi[k] = std::min(box.hi[k], static_cast<float>(hi));
    // float rounding of the bound: step outward so the clip never cuts inside it.
    if (double(out.lo[k]) > lo && out.lo[k] > box.lo[k]) out.lo[k] = std::nextafter(out.lo[k], -std::numeric_limits<float>::infinity());
    if (double(out.hi[k]) < hi && out.hi[k] < box.hi[k]) out.hi[k] = std::nextafter(out.hi[k], std::numeric_limits<float>::infinity());
  }
  return out;
}


void triangle_neighbours(Span<const VertexIndex> triangles, Span<TriangleIndex> out) {
  const std::size_t n = triangles.size() / 3;
  // Every directed edge (a, b) as (min, max, direction, corner), sorted: an edge two triangles
  // share in opposite directions is the only pair with its key.
  struct Edge {
    std::uint64_t key;
    std::uint32_t corner;  // 3t + k, the corner opposite the edge
    bool forward;          // a < b
  };
  std::vector<Edge> e(3 * n);
  for (std::size_t t = 0; t < n; ++t)
    for (int k = 0; k < 3; ++k) {
      const VertexIndex a = triangles[3 * t + (k + 1) % 3], b = triangles[3 * t + (k + 2) % 3];
      e[3 * t + k] = {std::uint64_t(std::min(a, b)) << 32 | std::max(a, b), static_cast<std::uint32_t>(3 * t + k), a < b};
    }
  std::sort(e.begin(), e.end(), [](const Edge& x, const Edge& y) { return x.key != y.key ? x.key < y.key : x.corner < y.corner; });
  for (std::size_t i = 0; i < 3 * n; ++i) out[i] = kNoTriangle;
  for (std::size_t i = 0; i < e.size();) {
    std::size_t j = i;
    while (j < e.size() && e[j].key == e[i].key) ++j;
    if (j - i == 2 && e[i].forward != e[i + 1].forward && (e[i].key >> 32) != (e[i].key & 0xffffffffu)) {
      out[e[i].corner] = e[i + 1].corner / 3;
      out[e[i + 1].corner] = e[i].corner / 3;
    }
    i = j;
  }
}

bool walk_to_point(Span<const MappingTriangle> tris, Span<const TriangleIndex> neighbours, TriangleIndex start, const Vec3& V,
                   int max_steps, Candidate* out, double* score) {
  bool found = false;
  double best = -std::numeric_limits<double>::infinity();
  TriangleIndex t = start, previous = kNoTriangle;
  for (int step = 0; step < max_steps && t < tris.size(); ++step) {
    Candidate c;
    if (!map_point(tris[t], t, V, Direction::kExact, &c)) break;
    const double w[3] = {1 - c.u - c.v, c.u, c.v};
    const int k = w[0] <= w[1] && w[0] <= w[2] ? 0 : w[1] <= w[2] ? 1 : 2;
    if (!found || w[k] > best) {
      *out = c;
      best = w[k];
      found = true;
    }
    if (w[k] >= 0) break;
    const TriangleIndex next = neighbours[3 * std::size_t(t) + k];
    if (next == previous) break;  // back and forth across one edge: V lies past both
    previous = t;
    t = next;
  }
  // Heuristics 1 and 5 among the triangle found and its neighbours: inside first, then the
  // smallest |d| (a fold can hold V inside two parallel triangles at different heights).
  if (found && best >= 0) {
    const TriangleIndex at = out->triangle;
    for (int k = 0; k < 3; ++k) {
      const TriangleIndex nb = neighbours[3 * std::size_t(at) + k];
      Candidate c;
      if (nb >= tris.size() || !map_point(tris[nb], nb, V, Direction::kExact, &c) || !c.inside) continue;
      if (std::fabs(c.d) < std::fabs(out->d)) *out = c;
    }
  }
  *score = best;
  return found;
}

}  // namespace dermis
