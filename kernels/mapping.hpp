// Point-to-surface mapping and reconstruction (Soon 2006, sections 4.2 to 4.4).
//
// A point V is mapped to a control triangle ABC with vertex normals NA, NB, NC:
//   * the triangle A'B'C' parallel to ABC through V is built by moving A, B, C along their
//     vertex normals to the plane through V parallel to ABC (fig. 4.5);
//   * (u, v) are the barycentric coordinates of V in A'B'C' (eq. 4.3);
//   * P = (1-u-v)A + uB + vC is the ray origin and N_P = (1-u-v)NA + uNB + vNC the
//     interpolated normal (eq. 4.1);
//   * d is the signed distance from P to V, positive on the side the face normal points to
//     (eq. 4.2: V = P + d * N_P / |N_P|).
// Reconstruction (eq. 4.4, 4.5) applies (I, u, v, d) to the present state of the control.
//
// Eq. 4.5 is not the exact inverse of eq. 4.3: V - P is parallel to
//   M = sum_i w_i N_i / (N_i . n)      (n the unit face normal, w = (1-u-v, u, v)),
// not to N_P. Direction::kThesis uses N_P (eq. 4.5); Direction::kExact (the default) uses M,
// which rebuilds V exactly on the unmodified control. The stored d is the same in both.
#pragma once

#include <cmath>

#include "kernels/types.hpp"

namespace dermis {

enum class Direction : std::uint8_t {
  kThesis = 0,  // eq. 4.5: V = P + d N_P / |N_P|
  kExact = 1,   // V = P + d M / |M|, M = sum w_i N_i / (N_i . n)
};
const char* to_string(Direction d);

// Per-triangle data precomputed once per control (floats, 124 bytes).
struct MappingTriangle {
  float a[3];    // vertex A
  float e1[3];   // B - A
  float e2[3];   // C - A
  float n[3];    // unit face normal
  float ma[3];   // NA / (NA . n)
  float db[3];   // NB / (NB . n) - ma
  float dc[3];   // NC / (NC . n) - ma
  float na[3];   // NA
  float dnb[3];  // NB - NA
  float dnc[3];  // NC - NA
  std::uint32_t usable;  // 0 if the face is degenerate or a vertex normal is (nearly) tangent to it
};

// Builds the mapping data of one triangle. `min_normal_dot` is the smallest allowed N_i . n:
// a vertex normal more tangent than that makes the parallel triangle ill-defined.
MappingTriangle make_mapping_triangle(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& na,
                                      const Vec3& nb, const Vec3& nc, double min_normal_dot = 1e-3);

// One candidate mapping of a point to a triangle.
struct Candidate {
  TriangleIndex triangle = kNoTriangle;
  double u = 0, v = 0, d = 0;
  double error = 0;     // |V - reconstruct(u, v, d)| on this control with the chosen direction
  bool inside = false;  // u, v in [0, 1] and u + v <= 1
};

struct HeuristicSettings;
// Maps V to triangle t. Returns false (and leaves `out` alone) when the triangle is unusable or
// the parallel triangle through V is degenerate or flipped, and, when `range` is given, when
// (u, v) fails heuristic 2 (a candidate that would be rejected whatever the incumbent).
bool map_point(const MappingTriangle& t, TriangleIndex id, const Vec3& V, Direction direction, Candidate* out,
               const HeuristicSettings* range = nullptr);

// A necessary condition for heuristic 2, cheaper than map_point: the parallel triangle at V's
// height h has its vertices moved in the plane by at most |h| m (m the largest in-plane part of
// N_i / (N_i . n)) from A, B, C, so a V that map_point places with u, v, u + v in [alpha, beta]
// has its barycentric coordinates in ABC itself (b_i, gradients g_i in the plane) within
// L |h| m |g_i| of that range, L = 1 + 2 (2 max(0, -alpha) + max(0, beta - 1)) bounding the sum
// of |w_i| over the accepted weights. `may_pass_range` is false only for points map_point
// rejects with that range (with a margin for its arithmetic: the floats of t and rounding);
// an unusable or degenerate triangle always passes (map_point rejects it). One cache line.
struct alignas(64) RangeFilter {
  float a[3];        // vertex A, as in MappingTriangle
  float n[3];        // unit face normal, as in MappingTriangle
  float g1[3];       // gradient of b1 = u at h = 0: (e2 x n) / ((e1 x e2) . n)
  float g2[3];       // gradient of b2 = v at h = 0: (n x e1) / ((e1 x e2) . n)
  float c[3];        // slack per unit |h| of b0, b1, b2: L m |g_i|, padded
  float g = 0;       // largest |g_i|, for the rounding margin
};
RangeFilter make_range_filter(const MappingTriangle& t, double alpha, double beta);
inline bool may_pass_range(const RangeFilter& f, const Vec3& V, double alpha, double beta) {
  const double wx = V.x - f.a[0], wy = V.y - f.a[1], wz = V.z - f.a[2];
  const double h = wx * f.n[0] + wy * f.n[1] + wz * f.n[2];
  const double b1 = wx * f.g1[0] + wy * f.g1[1] + wz * f.g1[2];
  const double b2 = wx * f.g2[0] + wy * f.g2[1] + wz * f.g2[2];
  const double b0 = 1 - b1 - b2;
  const double ah = std::fabs(h);
  const double tol = 1e-4 + 1e-5 * double(f.g) * (std::fabs(wx) + std::fabs(wy) + std::fabs(wz));
  const double s0 = f.c[0] * ah + tol, s1 = f.c[1] * ah + tol, s2 = f.c[2] * ah + tol;
  // Written as rejections, so that a NaN (a degenerate triangle) passes.
  return !(b1 < alpha - s1 || b1 > beta + s1 || b2 < alpha - s2 || b2 > beta + s2 || b0 < 1 - beta - s0 ||
           b0 > 1 - alpha + s0);
}

// |V - rebuilt| for a mapping (u, v, d) to t rebuilt along `direction` (map_point's error for
// the other direction without solving the mapping again; 0 when the direction is undefined).
double rebuild_distance(const MappingTriangle& t, const Vec3& V, double u, double v, double d, Direction direction);

// Settings of the sequential heuristics of section 4.3.1.
struct HeuristicSettings {
  double alpha = -0.1;  // accepted barycentric range [alpha, beta] for u, v and u + v
  double beta = 1.1;
  double max_abs_d = std::numeric_limits<double>::infinity();  // |d| threshold
  double max_error = 0;  // absolute reconstruction-error threshold
};

// The heuristics, in the thesis's order. `incumbent` is null when the vertex has none.
// Returns true when `s` becomes the new incumbent:
//   1. the incumbent maps inside its triangle and s does not: reject;
//   2. u, v or u + v outside [alpha, beta]: reject;
//   3. |d| above the threshold: reject;
//   4. reconstruction error above the threshold: reject;
//   5. |d| larger than the incumbent's: reject;
//   6. error larger than the incumbent's: reject;
//   7. accept.
bool heuristics_accept(const HeuristicSettings& h, const Candidate* incumbent, const Candidate& s);

// A box holding every point V inside `box` that maps to triangle t with u, v and u + v in
// [alpha, beta] (heuristic 2). X(u, v, h) = P(u, v) + h M(u, v) is affine in (u, v) for fixed h
// and in h for fixed (u, v), so over the accepted barycentric triangle and the heights h that
// `box` spans, X stays in the convex hull of the six corner images; their bounding box, padded
// for rounding and clipped to `box`, is returned. Points outside it fail heuristic 2 whatever
// the incumbent, so a search may skip them without changing the chosen mapping. An unusable
// triangle gives an empty box.
// `slices` > 1 splits the height range into that many equal parts and writes one box per part
// into out[0..slices) (a tighter cover of a tall, oblique region); returns the number written.
Box3 accepted_region_box(const MappingTriangle& t, const Box3& box, double alpha, double beta);
int accepted_region_boxes(const MappingTriangle& t, const Box3& box, double alpha, double beta, int slices, Box3* out);

// A bound of the heuristic-2 regions of a group of triangles (the children of one coarse
// triangle), for skipping the whole group. A point V that maps to triangle t with u, v and u + v
// in [alpha, beta] is V = P(u, v) + h M(u, v) (see accepted_region_box): P lies in t's triangle
// stretched to [alpha, beta], and M, affine in (u, v), in the convex hull of its values at that
// triangle's corners. So every such V, for every usable t of the group, lies in the double cone
// swept by a ball holding all stretched triangles along the directions of a cone holding all
// corner values of M: |perp| <= r + (|along| + r) tan(theta), with (along, perp) the components
// of V - center along and across the axis. Padded for rounding; `all` when theta is too wide
// to bound (the test then passes everything). A group without a usable triangle has none.
struct RegionCone {
  double center[3] = {0, 0, 0};
  double axis[3] = {0, 0, 1};
  double radius = 0, tan_theta = 0;
  bool all = true;    // no bound: every point may be in a region
  bool none = false;  // no usable triangle: no point is
};
RegionCone region_cone(const MappingTriangle* t, std::size_t n, double alpha, double beta);
inline bool may_be_in_region(const RegionCone& c, const float* p) {
  if (c.none) return false;
  if (c.all) return true;
  const double w[3] = {p[0] - c.center[0], p[1] - c.center[1], p[2] - c.center[2]};
  const double along = w[0] * c.axis[0] + w[1] * c.axis[1] + w[2] * c.axis[2];
  const double q[3] = {w[0] - along * c.axis[0], w[1] - along * c.axis[1], w[2] - along * c.axis[2]};
  const double perp2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
  const double lim = c.radius + (std::fabs(along) + c.radius) * c.tan_theta;
  return perp2 <= lim * lim;
}

// A box holding every point of `box` that may_be_in_region(c, .) accepts: `box` itself when the
// cone is unbounded, an invalid (empty) box when it has no region. With a ~1e-6 relative margin,
// so that rounding in the cone test cannot accept a point outside it. Along the axis the cone
// spans what the box does; across it, the radius at the farthest height the box reaches, so a
// search over a tall box around a smooth group visits a narrow column instead of the whole box.
Box3 region_cone_box(const RegionCone& c, const Box3& box);

// Reconstructs one point from (u, v, d) on triangle (a, b, c) with vertex normals (na, nb, nc).
Vec3 reconstruct_point(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& na, const Vec3& nb,
                       const Vec3& nc, double u, double v, double d, Direction direction);

// The same in two steps, for many points on one triangle: what depends on the triangle alone
// (its corners, normals and N_i . n), then each point. The arithmetic is reconstruct_point's,
// operation for operation, so the results are the same to the bit.
struct RebuildFrame {
  Vec3 a, b, c, na, nb, nc;
  double ka = 0, kb = 0, kc = 0;  // N_i . n (exact direction)
};
RebuildFrame rebuild_frame(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& na, const Vec3& nb, const Vec3& nc);
inline Vec3 rebuild(const RebuildFrame& f, double u, double v, double d, Direction direction) {
  const double w = 1.0 - u - v;
  const Vec3 P = f.a * w + f.b * u + f.c * v;  // eq. 4.4
  Vec3 dir;
  if (direction == Direction::kExact && f.ka != 0 && f.kb != 0 && f.kc != 0) {
    dir = f.na * (w / f.ka) + f.nb * (u / f.kb) + f.nc * (v / f.kc);
  } else {
    dir = f.na * w + f.nb * u + f.nc * v;  // N_P, eq. 4.4 (and a tangent normal on an edited control)
  }
  const double len = norm(dir);
  return len > 0 ? P + dir * (d / len) : P;  // eq. 4.5
}

// One stored mapping record, as in the skin file.
struct MappingRecord {
  TriangleIndex triangle;  // kNoTriangle when unmapped
  float u, v, d;
};

// The triangle across each edge of a mesh: out[3t + k] is the triangle that shares the edge
// opposite corner k of t (its corners k+1 and k+2) in the other direction, kNoTriangle on a
// border, a non-manifold edge or an edge two triangles share in the same direction.
void triangle_neighbours(Span<const VertexIndex> triangles, Span<TriangleIndex> out);

// From `start`, walks across the edges of `tris` (neighbours as triangle_neighbours gives them)
// toward the triangle that V maps inside (eq. 4.3, the parallel triangle through V, exact
// direction): each step leaves across the edge opposite the most negative barycentric
// coordinate, for at most `max_steps` triangles, stopping inside a triangle, at a border or at
// an unusable triangle. *out receives the triangle visited with the largest smallest
// coordinate (`*score`; >= 0: inside); false when no triangle on the way could map V.
bool walk_to_point(Span<const MappingTriangle> tris, Span<const TriangleIndex> neighbours, TriangleIndex start, const Vec3& V,
                   int max_steps, Candidate* out, double* score);

// Reconstructs every mapped record into `out` (3 floats per record; unmapped records untouched).
// `xyz`, `normals`: the control's positions and unit vertex normals; `triangles`: its index
// triples. Each record's triangle must be < triangle count (the caller validates).
// `d_scale` multiplies every d (1: the stored lengths).
void reconstruct_points(Span<const float> xyz, Span<const float> normals, Span<const VertexIndex> triangles,
                        Span<const MappingRecord> records, Direction direction, Span<float> out, double d_scale = 1.0);

}  // namespace dermis
