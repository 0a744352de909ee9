// Kernel tests with analytic answers.
#include <catch2/catch.hpp>

#include <random>

#include "kernels/border.hpp"
#include "kernels/loop_subdivision.hpp"
#include "kernels/mapping.hpp"
#include "kernels/mesh_stats.hpp"
#include "kernels/metrics.hpp"
#include "kernels/normals.hpp"

using namespace dermis;

namespace {

struct Tri {
  Vec3 a, b, c, na, nb, nc;
  MappingTriangle mt() const { return make_mapping_triangle(a, b, c, na, nb, nc); }
};

Vec3 random_unit(std::mt19937& rng) {
  std::normal_distribution<double> g;
  return normalized(Vec3{g(rng), g(rng), g(rng)});
}

// A random triangle with vertex normals within `spread` radians-ish of its face normal.
Tri random_triangle(std::mt19937& rng, double spread) {
  std::uniform_real_distribution<double> U(-1, 1);
  Tri t;
  for (;;) {
    t.a = {U(rng), U(rng), U(rng)};
    t.b = {U(rng), U(rng), U(rng)};
    t.c = {U(rng), U(rng), U(rng)};
    const Vec3 cr = cross(t.b - t.a, t.c - t.a);
    // Reasonably shaped: area not tiny relative to the longest edge squared.
    const double l = std::max({norm(t.b - t.a), norm(t.c - t.b), norm(t.a - t.c)});
    if (norm(cr) > 0.3 * l * l) break;
  }
  const Vec3 n = face_normal(t.a, t.b, t.c);
  t.na = normalized(n + random_unit(rng) * spread);
  t.nb = normalized(n + random_unit(rng) * spread);
  t.nc = normalized(n + random_unit(rng) * spread);
  return t;
}

Vec3 exact_direction(const Tri& t, double u, double v) {
  const Vec3 n = face_normal(t.a, t.b, t.c);
  return t.na * ((1 - u - v) / dot(t.na, n)) + t.nb * (u / dot(t.nb, n)) + t.nc * (v / dot(t.nc, n));
}

// The closed octahedron with unit vertices: valence 4 everywhere.
TriangleMesh octahedron() {
  TriangleMesh oct;
  oct.xyz = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
  oct.triangles = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  return oct;
}

// The octahedron subdivided `levels` times (coarse) and twice more (fine), with the fine mesh's
// vertex normals: group g is coarse triangle g's sixteen children, as in a control subdivided
// twice.
struct SubdividedGroups {
  TriangleMesh coarse, fine;
  std::vector<float> normals;
  explicit SubdividedGroups(int levels)
      : coarse(loop_subdivide(octahedron(), levels)), fine(loop_subdivide(coarse, 2)), normals(fine.xyz.size()) {
    vertex_normals(fine.xyz, fine.triangles, NormalWeighting::kEqual, normals);
  }
  // Group g's mapping triangles into out[0..16); `box` (if given) is extended by their vertices.
  void group(std::size_t g, MappingTriangle* out, Box3* box = nullptr) const {
    for (int c = 0; c < 16; ++c) {
      const VertexIndex* f = fine.triangles.data() + 3 * (16 * g + c);
      out[c] = make_mapping_triangle(load3(fine.xyz.data(), f[0]), load3(fine.xyz.data(), f[1]), load3(fine.xyz.data(), f[2]),
                                     load3(normals.data(), f[0]), load3(normals.data(), f[1]), load3(normals.data(), f[2]));
      if (box)
        for (int k = 0; k < 3; ++k) box->extend(fine.xyz.data() + 3 * f[k]);
    }
  }
};

}  // namespace

TEST_CASE("a point on the triangle maps to d = 0 and its own barycentrics", "[kernels][mapping]") {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> U(0, 1);
  for (int i = 0; i < 1000; ++i) {
    const Tri t = random_triangle(rng, 0.4);
    double u = U(rng), v = U(rng);
    if (u + v > 1) { u = 1 - u; v = 1 - v; }
    const Vec3 P = t.a * (1 - u - v) + t.b * u + t.c * v;
    Candidate c;
    REQUIRE(map_point(t.mt(), 0, P, Direction::kThesis, &c));
    CHECK(c.u == Approx(u).margin(1e-6));
    CHECK(c.v == Approx(v).margin(1e-6));
    CHECK(c.d == Approx(0).margin(1e-6));
    CHECK(c.inside == (u >= 0 && v >= 0 && u + v <= 1));
  }
}

TEST_CASE("with equal vertex normals a point offset along the normal maps back exactly", "[kernels][mapping]") {
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> U(-0.1, 1.1), D(-0.5, 0.5);
  for (int i = 0; i < 1000; ++i) {
    Tri t = random_triangle(rng, 0.0);
    const Vec3 n = normalized(face_normal(t.a, t.b, t.c) + random_unit(rng) * 0.3);  // tilted, shared
    t.na = t.nb = t.nc = n;
    const double u = U(rng), v = U(rng), d = D(rng);
    const Vec3 V = t.a * (1 - u - v) + t.b * u + t.c * v + n * d;  // eq. 4.5 with N_P = n
    Candidate c;
    REQUIRE(map_point(t.mt(), 0, V, Direction::kThesis, &c));
    CHECK(c.u == Approx(u).margin(1e-5));
    CHECK(c.v == Approx(v).margin(1e-5));
    CHECK(c.d == Approx(d).margin(1e-5));
    CHECK(c.error < 1e-5);
    for (Direction dir : {Direction::kThesis, Direction::kExact}) {
      const Vec3 r = reconstruct_point(t.a, t.b, t.c, t.na, t.nb, t.nc, c.u, c.v, c.d, dir);
      CHECK(norm(r - V) < 1e-5);
    }
  }
}

TEST_CASE("random round trips: the exact direction inverts eq. 4.3, eq. 4.5 does not", "[kernels][mapping]") {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-0.1, 1.1), D(-0.3, 0.3);
  double worst_exact = 0, worst_thesis = 0;
  for (int i = 0; i < 5000; ++i) {
    const Tri t = random_triangle(rng, 0.25);
    const double u = U(rng), v = U(rng), d = D(rng);
    const Vec3 P = t.a * (1 - u - v) + t.b * u + t.c * v;
    const Vec3 V = P + normalized(exact_direction(t, u, v)) * d;  // on the parallel triangle through V
    Candidate c;
    if (!map_point(t.mt(), 0, V, Direction::kExact, &c)) continue;
    CHECK(c.u == Approx(u).margin(1e-4));
    CHECK(c.v == Approx(v).margin(1e-4));
    CHECK(c.d == Approx(d).margin(1e-4));
    const Vec3 exact = reconstruct_point(t.a, t.b, t.c, t.na, t.nb, t.nc, c.u, c.v, c.d, Direction::kExact);
    const Vec3 thesis = reconstruct_point(t.a, t.b, t.c, t.na, t.nb, t.nc, c.u, c.v, c.d, Direction::kThesis);
    worst_exact = std::max(worst_exact, norm(exact - V));
    worst_thesis = std::max(worst_thesis, norm(thesis - V));
    // Eq. 4.5 deviates by |d| times the angle between N_P and M, never more than |d| * 2.
    CHECK(norm(thesis - V) <= 2 * std::fabs(d) + 1e-6);
  }
  CHECK(worst_exact < 1e-5);
  CHECK(worst_thesis > 1e-3);  // the subtlety the brief names is real
}

TEST_CASE("reconstruction's arithmetic is pinned to the bit, one point or a run of records on one triangle", "[kernels][mapping]") {
  // Lossless skins hold the floats whose rebuild rounds to the scan's positions, so the rebuild
  // must keep its arithmetic, operation for operation: eq. 4.4 and 4.5 written out here as the
  // first skins were decoded, against reconstruct_point and against reconstruct_points, which
  // keeps a triangle's frame across consecutive records.
  const auto literal = [](const Tri& t, double u, double v, double d, Direction dir) {
    const double w = 1.0 - u - v;
    const Vec3 P = t.a * w + t.b * u + t.c * v;
    Vec3 m = t.na * w + t.nb * u + t.nc * v;
    if (dir == Direction::kExact) {
      const Vec3 n = normalized(cross(t.b - t.a, t.c - t.a));
      const double ka = dot(t.na, n), kb = dot(t.nb, n), kc = dot(t.nc, n);
      if (ka != 0 && kb != 0 && kc != 0) m = t.na * (w / ka) + t.nb * (u / kb) + t.nc * (v / kc);
    }
    const double len = norm(m);
    return len > 0 ? P + m * (d / len) : P;
  };
  std::mt19937 rng(31);
  std::uniform_real_distribution<double> U(-0.1, 1.1), D(-0.3, 0.3);
  std::uniform_int_distribution<int> Run(1, 6);
  // A control of random triangles (one with a normal in its plane: the N_P fallback).
  std::vector<Tri> tris;
  for (int i = 0; i < 40; ++i) tris.push_back(random_triangle(rng, 0.4));
  tris[7] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 0}, normalized(Vec3{0, 1, 1})};  // N_B . n = 0
  std::vector<float> xyz, normals;
  std::vector<VertexIndex> faces;
  for (const Tri& t : tris) {
    for (const Vec3* p : {&t.a, &t.b, &t.c}) { const float f[3] = {float(p->x), float(p->y), float(p->z)}; xyz.insert(xyz.end(), f, f + 3); }
    for (const Vec3* p : {&t.na, &t.nb, &t.nc}) { const float f[3] = {float(p->x), float(p->y), float(p->z)}; normals.insert(normals.end(), f, f + 3); }
    for (int k = 0; k < 3; ++k) faces.push_back(static_cast<VertexIndex>(faces.size()));
  }
  // As the kernel sees them: corners and normals through float.
  std::vector<Tri> seen(tris.size());
  for (std::size_t i = 0; i < tris.size(); ++i) {
    const std::size_t o = 9 * i;
    seen[i] = {load3(&xyz[o]), load3(&xyz[o + 3]), load3(&xyz[o + 6]), load3(&normals[o]), load3(&normals[o + 3]), load3(&normals[o + 6])};
  }
  // Records in runs on one triangle, then another (sometimes the same again), and holes.
  std::vector<MappingRecord> records;
  std::uniform_int_distribution<int> Pick(0, int(tris.size()) - 1);
  while (records.size() < 3000) {
    const int t = Pick(rng), run = Run(rng);
    for (int k = 0; k < run; ++k)
      records.push_back({static_cast<TriangleIndex>(t), float(U(rng)), float(U(rng)), float(D(rng))});
    if (records.size() % 7 == 0) records.push_back({kNoTriangle, 0, 0, 0});
  }
  for (Direction dir : {Direction::kExact, Direction::kThesis}) {
    for (double scale : {1.0, 1.7}) {
      std::vector<float> out(3 * records.size(), -7.0f);
      reconstruct_points(xyz, normals, faces, records, dir, out, scale);
      std::size_t differ = 0;
      for (std::size_t i = 0; i < records.size(); ++i) {
        const MappingRecord& r = records[i];
        if (r.triangle == kNoTriangle) {
          CHECK(out[3 * i] == -7.0f);  // left alone
          continue;
        }
        const Tri& t = seen[r.triangle];
        const Vec3 want = literal(t, r.u, r.v, scale * r.d, dir);
        const Vec3 one = reconstruct_point(t.a, t.b, t.c, t.na, t.nb, t.nc, r.u, r.v, scale * r.d, dir);
        float w[3];
        store3(w, want);
        differ += !(one.x == want.x && one.y == want.y && one.z == want.z);
        differ += !(out[3 * i] == w[0] && out[3 * i + 1] == w[1] && out[3 * i + 2] == w[2]);
      }
      CHECK(differ == 0);
    }
  }
}

TEST_CASE("mapping stores the same d whichever direction is chosen", "[kernels][mapping]") {
  std::mt19937 rng(4);
  for (int i = 0; i < 200; ++i) {
    const Tri t = random_triangle(rng, 0.3);
    const Vec3 V = (t.a + t.b + t.c) * (1.0 / 3) + face_normal(t.a, t.b, t.c) * 0.2 + random_unit(rng) * 0.05;
    Candidate c1, c2;
    REQUIRE(map_point(t.mt(), 0, V, Direction::kThesis, &c1));
    REQUIRE(map_point(t.mt(), 0, V, Direction::kExact, &c2));
    CHECK(c1.u == c2.u);
    CHECK(c1.v == c2.v);
    CHECK(c1.d == c2.d);
    CHECK(c2.error <= c1.error + 1e-12);
  }
}

TEST_CASE("a tangent vertex normal makes the triangle unusable - a flipped parallel triangle is no mapping", "[kernels][mapping]") {
  const Vec3 a{0, 0, 0}, b{1, 0, 0}, c{0, 1, 0}, up{0, 0, 1};
  const MappingTriangle bad = make_mapping_triangle(a, b, c, up, Vec3{1, 0, 0}, up);
  CHECK(bad.usable == 0);
  Candidate cand;
  CHECK_FALSE(map_point(bad, 0, Vec3{0.2, 0.2, 0.1}, Direction::kThesis, &cand));
  // Normals converging below the face: far below, the parallel triangle flips.
  const Vec3 na = normalized(Vec3{1, 1, 1}), nb = normalized(Vec3{-1, 0.5, 1}), nc = normalized(Vec3{0.5, -1, 1});
  const MappingTriangle t = make_mapping_triangle(a, b, c, na, nb, nc);
  CHECK(t.usable == 1);
  CHECK(map_point(t, 0, Vec3{0.3, 0.3, 0.1}, Direction::kThesis, &cand));
  CHECK_FALSE(map_point(t, 0, Vec3{0.3, 0.3, 0.5}, Direction::kThesis, &cand));  // A'B'C' flipped at h = 0.5
}

TEST_CASE("the sequential heuristics follow section 4.3.1 in order", "[kernels][heuristics]") {
  HeuristicSettings h;
  h.max_error = 0.01;
  h.max_abs_d = 1.0;
  Candidate inside;
  inside.u = 0.3; inside.v = 0.3; inside.d = 0.5; inside.error = 0.001; inside.inside = true;
  Candidate outside;
  outside.u = -0.05; outside.v = 0.5; outside.d = 0.1; outside.error = 0.0001; outside.inside = false;
  // 1: an outside set never replaces an inside incumbent, even when closer and more accurate.
  CHECK_FALSE(heuristics_accept(h, &inside, outside));
  // Without an incumbent the outside set is taken.
  CHECK(heuristics_accept(h, nullptr, outside));
  // An inside set replaces an outside incumbent only if it also wins on |d| and error (5, 6).
  CHECK_FALSE(heuristics_accept(h, &outside, inside));
  Candidate inside_close = inside;
  inside_close.d = -0.05;
  inside_close.error = 0.00005;
  CHECK(heuristics_accept(h, &outside, inside_close));
  // 2: the barycentric range [alpha, beta] applies to u, v and u + v.
  Candidate far = outside;
  far.u = -0.2;
  CHECK_FALSE(heuristics_accept(h, nullptr, far));
  far.u = 0.6; far.v = 0.6;  // u + v = 1.2 > beta
  CHECK_FALSE(heuristics_accept(h, nullptr, far));
  // 3: |d| threshold; 4: error threshold.
  Candidate deep = inside;
  deep.d = -1.5;
  CHECK_FALSE(heuristics_accept(h, nullptr, deep));
  Candidate sloppy = inside;
  sloppy.error = 0.02;
  CHECK_FALSE(heuristics_accept(h, nullptr, sloppy));
  // 5 and 6: larger |d| or larger error than the incumbent is rejected; ties are taken.
  Candidate worse_d = inside;
  worse_d.d = 0.6;
  CHECK_FALSE(heuristics_accept(h, &inside, worse_d));
  Candidate worse_e = inside;
  worse_e.d = 0.4;
  worse_e.error = 0.002;
  CHECK_FALSE(heuristics_accept(h, &inside, worse_e));
  CHECK(heuristics_accept(h, &inside, inside));
}

TEST_CASE("accepted-region boxes hold every point that passes heuristic 2", "[kernels][mapping]") {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(-0.1, 1.1), D(-0.6, 0.6);
  for (int i = 0; i < 300; ++i) {
    const Tri t = random_triangle(rng, 0.3);
    const MappingTriangle mt = t.mt();
    Box3 box;
    for (const Vec3& p : {t.a, t.b, t.c}) {
      const float f[3] = {float(p.x), float(p.y), float(p.z)};
      box.extend(f);
    }
    for (int k = 0; k < 3; ++k) { box.lo[k] -= 0.7f; box.hi[k] += 0.7f; }
    Box3 slices[4];
    const int ns = accepted_region_boxes(mt, box, -0.1, 1.1, 4, slices);
    for (int j = 0; j < 200; ++j) {
      double u = U(rng), v = U(rng);
      if (u + v > 1.1) continue;
      const Vec3 P = t.a * (1 - u - v) + t.b * u + t.c * v;
      const Vec3 V = P + normalized(exact_direction(t, u, v)) * D(rng);
      const float f[3] = {float(V.x), float(V.y), float(V.z)};
      if (!box.contains(f)) continue;
      bool in = false;
      for (int s = 0; s < ns; ++s) in = in || slices[s].contains(f);
      CHECK(in);
      CHECK(accepted_region_box(mt, box, -0.1, 1.1).contains(f));
    }
  }
}

TEST_CASE("the range filter passes every point map_point accepts with heuristic 2, and rejects most of the rest", "[kernels][mapping]") {
  // Points built on the edges of the accepted range (u, v or u + v at alpha or beta, where a
  // loose bound would show), inside it and outside, at every height; triangles with vertex
  // normals close to the face normal (a fine control) and far from it.
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> U(-0.3, 1.3), H(-1.5, 1.5), T(-1e-6, 1e-6);
  HeuristicSettings h;
  h.alpha = -0.1;
  h.beta = 1.1;
  for (double spread : {0.02, 0.4, 1.2}) {
    std::size_t accepted = 0, refused = 0, far = 0, far_filtered = 0;
    for (int i = 0; i < 400; ++i) {
      const Tri t = random_triangle(rng, spread);
      const MappingTriangle mt = t.mt();
      const RangeFilter f = make_range_filter(mt, h.alpha, h.beta);
      for (int j = 0; j < 200; ++j) {
        double u = U(rng), v = U(rng);
        switch (j % 4) {  // three in four on an edge of the range, to a millionth
          case 0: u = (j & 4 ? h.alpha : h.beta) + T(rng); break;
          case 1: v = (j & 4 ? h.alpha : h.beta) + T(rng); break;
          case 2: v = (j & 4 ? h.alpha : h.beta) - u + T(rng); break;
          default: break;
        }
        const Vec3 P = load3(mt.a) + load3(mt.e1) * u + load3(mt.e2) * v;
        const Vec3 M = load3(mt.ma) + load3(mt.db) * u + load3(mt.dc) * v;
        const Vec3 X = P + M * H(rng);
        const float p[3] = {float(X.x), float(X.y), float(X.z)};
        const Vec3 V = load3(p);
        Candidate c;
        const bool passes = may_pass_range(f, V, h.alpha, h.beta);
        if (map_point(mt, 0, V, Direction::kExact, &c, &h)) {
          ++accepted;
          if (!passes) FAIL_CHECK("spread " << spread << ": u " << c.u << " v " << c.v << " d " << c.d << " filtered out");
        } else {
          ++refused;
          // Built a tenth or more outside the range (on the edges, a bound cannot tell).
          const double out = std::max({h.alpha - u, u - h.beta, h.alpha - v, v - h.beta, h.alpha - u - v, u + v - h.beta});
          if (out > 0.1) {
            ++far;
            far_filtered += !passes;
          }
        }
      }
    }
    INFO("spread " << spread << ": " << accepted << " accepted, " << refused << " refused, " << far
                    << " of those a tenth out, " << far_filtered << " of those filtered");
    CHECK(accepted > 10000);
    CHECK(far > 10000);
    // Tight where the normals are close to the face's, as on a subdivided control.
    if (spread < 0.1) CHECK(far_filtered * 20 > far * 19);
    if (spread < 0.5) CHECK(far_filtered * 10 > far * 4);
  }
  // An unusable triangle passes everything (map_point refuses it).
  Tri flat = random_triangle(rng, 0.1);
  flat.na = normalized(cross(flat.b - flat.a, flat.c - flat.a) * 0.0 + (flat.b - flat.a));  // tangent
  const MappingTriangle mt = flat.mt();
  REQUIRE(mt.usable == 0);
  CHECK(may_pass_range(make_range_filter(mt, h.alpha, h.beta), flat.a + Vec3{5, 5, 5}, h.alpha, h.beta));
}

TEST_CASE("a group's region cone holds every point that passes heuristic 2 on one of its triangles", "[kernels][mapping]") {
  // The children of each triangle of a Loop-subdivided octahedron (sixteen per group, as in a
  // control subdivided twice), with their vertex normals; points at all heights, near and far.
  const SubdividedGroups groups(2);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(-0.1, 1.1), H(-3, 3), B(-2.5, 2.5);
  HeuristicSettings h;
  h.alpha = -0.1;
  h.beta = 1.1;
  std::size_t passed = 0, far_points = 0, pruned = 0, accepted = 0, smaller = 0;
  for (std::size_t g = 0; g < groups.coarse.triangle_count(); ++g) {
    MappingTriangle group[16];
    groups.group(g, group);
    const RegionCone cone = region_cone(group, 16, h.alpha, h.beta);
    REQUIRE_FALSE(cone.none);
    REQUIRE_FALSE(cone.all);  // a smooth group is bounded
    // Points built in a region: (u, v) in range on one triangle, any height.
    for (int j = 0; j < 400; ++j) {
      const MappingTriangle& t = group[j % 16];
      const double u = U(rng), v = U(rng), ht = H(rng);
      if (u + v > 1.1) continue;
      const Vec3 P = load3(t.a) + load3(t.e1) * u + load3(t.e2) * v;
      const Vec3 M = load3(t.ma) + load3(t.db) * u + load3(t.dc) * v;
      const Vec3 V = P + M * ht;
      const float f[3] = {float(V.x), float(V.y), float(V.z)};
      Candidate c;
      if (!map_point(t, 0, load3(f), Direction::kThesis, &c, &h)) continue;
      ++passed;
      CHECK(may_be_in_region(cone, f));
    }
    // Points anywhere: whatever passes heuristic 2 somewhere in the group is inside the cone,
    // and most of the rest is pruned.
    for (int j = 0; j < 400; ++j) {
      const float f[3] = {float(B(rng)), float(B(rng)), float(B(rng))};
      bool in_some = false;
      for (const MappingTriangle& t : group) {
        Candidate c;
        in_some = in_some || map_point(t, 0, load3(f), Direction::kThesis, &c, &h);
      }
      if (in_some) CHECK(may_be_in_region(cone, f));
      ++far_points;
      pruned += !may_be_in_region(cone, f);
    }
    // region_cone_box: of a box around the group, a part that still holds every point of the
    // box the cone accepts; for a tall box, a narrow column.
    Box3 around;
    for (const MappingTriangle& t : group) {
      for (const Vec3& p : {load3(t.a), load3(t.a) + load3(t.e1), load3(t.a) + load3(t.e2)}) {
        const float q[3] = {float(p.x), float(p.y), float(p.z)};
        around.extend(q);
      }
    }
    for (int k = 0; k < 3; ++k) {
      around.lo[k] -= 1.0f;
      around.hi[k] += 1.0f;
    }
    const Box3 column = region_cone_box(cone, around);
    REQUIRE(column.valid());
    double volume = 1, column_volume = 1;
    for (int k = 0; k < 3; ++k) {
      CHECK(column.lo[k] >= around.lo[k]);
      CHECK(column.hi[k] <= around.hi[k]);
      volume *= double(around.hi[k]) - around.lo[k];
      column_volume *= double(column.hi[k]) - column.lo[k];
    }
    smaller += column_volume < volume;
    std::uniform_real_distribution<double> X(around.lo[0], around.hi[0]), Y(around.lo[1], around.hi[1]), Z(around.lo[2], around.hi[2]);
    for (int j = 0; j < 2000; ++j) {
      const float f[3] = {float(X(rng)), float(Y(rng)), float(Z(rng))};
      if (!around.contains(f) || !may_be_in_region(cone, f)) continue;
      ++accepted;
      CHECK(column.contains(f));
    }
  }
  CHECK(passed > 10000);
  CHECK(pruned > far_points / 2);
  CHECK(accepted > 10000);
  CHECK(smaller > groups.coarse.triangle_count() / 2);
  // No region: nothing; unbounded: the whole box.
  RegionCone none, all;
  none.none = true;
  none.all = false;
  Box3 unit;
  const float lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  unit.extend(lo);
  unit.extend(hi);
  CHECK_FALSE(region_cone_box(none, unit).valid());
  const Box3 whole = region_cone_box(all, unit);
  CHECK((whole.lo[0] == 0 && whole.hi[2] == 1));
}

TEST_CASE("a smooth group's region cone box is a narrow column of a tall box", "[kernels][mapping]") {
  // Groups of a finer sphere-like surface (each spans a few degrees, as on a face model) in a
  // box ten group widths high and wide, as in the wide retries: the column is a part of it.
  const SubdividedGroups all(4);
  std::size_t narrow = 0, groups = 0;
  double ratio_sum = 0;
  for (std::size_t g = 0; g < all.coarse.triangle_count(); g += 7) {
    MappingTriangle group[16];
    Box3 around;
    all.group(g, group, &around);
    const RegionCone cone = region_cone(group, 16, -0.1, 1.1);
    REQUIRE_FALSE(cone.all);
    const float width = std::max({around.hi[0] - around.lo[0], around.hi[1] - around.lo[1], around.hi[2] - around.lo[2]});
    for (int k = 0; k < 3; ++k) {
      around.lo[k] -= 5 * width;
      around.hi[k] += 5 * width;
    }
    const Box3 column = region_cone_box(cone, around);
    double volume = 1, column_volume = 1;
    for (int k = 0; k < 3; ++k) {
      volume *= double(around.hi[k]) - around.lo[k];
      column_volume *= double(column.hi[k]) - column.lo[k];
    }
    ++groups;
    narrow += column_volume < 0.5 * volume;
    ratio_sum += column_volume / volume;
  }
  // (An axis-aligned box around a tilted column is wide: measured here, a third of the groups
  // under half the volume, 0.55 on average.)
  CHECK(narrow > groups / 3);
  CHECK(ratio_sum / double(groups) < 0.7);
}

TEST_CASE("vertex normals: equal weighting averages unit face normals, angle weighting by corner angle", "[kernels][normals]") {
  // A corner of a cube: three unit squares' worth of triangles meeting at the origin, but the
  // x face split into two triangles at the corner, the others into one there.
  TriangleMesh m;
  m.xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1};
  // z=0 face (normal -z... oriented outward from the cube interior at +): use normals +x +y +z.
  m.triangles = {0, 1, 2,   // normal +z
                 0, 3, 1,   // normal +y... (0,0,0),(0,0,1),(1,0,0): cross((0,0,1),(1,0,0)) = (0,1,0)
                 0, 2, 4,   // x = 0 plane: cross((0,1,0),(0,1,1)) = (1,0,0)
                 0, 4, 3};  // x = 0 plane again: cross((0,1,1),(0,0,1)) = (1,0,0)
  std::vector<float> n(m.xyz.size());
  vertex_normals(m.xyz, m.triangles, NormalWeighting::kEqual, n);
  const Vec3 eq = load3(n.data(), 0);
  CHECK(eq.x == Approx(2 / std::sqrt(6.0)));  // (2, 1, 1) / |.|: the split face counts twice
  CHECK(eq.y == Approx(1 / std::sqrt(6.0)));
  CHECK(eq.z == Approx(1 / std::sqrt(6.0)));
  vertex_normals(m.xyz, m.triangles, NormalWeighting::kAngle, n);
  const Vec3 an = load3(n.data(), 0);  // corner angles: 90, 90, 45, 45 degrees -> (1, 1, 1)
  CHECK(an.x == Approx(1 / std::sqrt(3.0)));
  CHECK(an.y == Approx(1 / std::sqrt(3.0)));
  CHECK(an.z == Approx(1 / std::sqrt(3.0)));
}

namespace {
// A regular triangulated grid in the plane z = 0.5x + 0.25y, size n x n vertices.
TriangleMesh plane_grid(int n) {
  TriangleMesh m;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) m.xyz.insert(m.xyz.end(), {float(i), float(j), float(0.5 * i + 0.25 * j)});
  for (int j = 0; j + 1 < n; ++j)
    for (int i = 0; i + 1 < n; ++i) {
      const VertexIndex a = j * n + i, b = a + 1, c = a + n, d = c + 1;
      m.triangles.insert(m.triangles.end(), {a, b, d, a, d, c});
    }
  return m;
}
}  // namespace

TEST_CASE("Loop subdivision: counts, planarity, and the stated rules", "[kernels][loop]") {
  const TriangleMesh g = plane_grid(6);
  const EdgeTable e = build_edge_table(g.triangles);
  const TriangleMesh s = loop_subdivide(g);
  CHECK(s.vertex_count() == g.vertex_count() + e.keys.size());
  CHECK(s.triangle_count() == 4 * g.triangle_count());
  // Affine invariance: a planar mesh stays in its plane (every rule is an affine combination).
  for (std::size_t i = 0; i < s.vertex_count(); ++i)
    CHECK(s.xyz[3 * i + 2] == Approx(0.5 * s.xyz[3 * i] + 0.25 * s.xyz[3 * i + 1]).margin(1e-5));
  // Two levels: x16 triangles; the subdivided face list depends only on the input face list.
  const TriangleMesh s2 = loop_subdivide(g, 2);
  CHECK(s2.triangle_count() == 16 * g.triangle_count());
  TriangleMesh moved = g;
  for (float& x : moved.xyz) x = x * 3 + 1;
  CHECK(loop_subdivide(moved, 2).triangles == s2.triangles);

  // The rules on a closed octahedron (valence 4 everywhere): beta(4) = (5/8 - (3/8)^2) / 4.
  const TriangleMesh oct = octahedron();
  const TriangleMesh so = loop_subdivide(oct);
  const double beta = (0.625 - 0.375 * 0.375) / 4;
  CHECK(so.xyz[0] == Approx(1 - 4 * beta));  // neighbours of +x sum to (0,0,0) in x... plus -x? no: +-y, +-z
  CHECK(so.xyz[1] == Approx(0).margin(1e-7));
  // Edge (0, 2): 3/8 (v0 + v2) + 1/8 (v4 + v5).
  const EdgeTable oe = build_edge_table(oct.triangles);
  const std::uint64_t key = (std::uint64_t(0) << 32) | 2;
  const auto it = std::lower_bound(oe.keys.begin(), oe.keys.end(), key);
  REQUIRE(*it == key);
  const std::size_t ev = oct.vertex_count() + static_cast<std::size_t>(it - oe.keys.begin());
  CHECK(so.xyz[3 * ev] == Approx(0.375));
  CHECK(so.xyz[3 * ev + 1] == Approx(0.375));
  CHECK(so.xyz[3 * ev + 2] == Approx(0).margin(1e-7));

  // Boundary rules on a single triangle: corners fixed (one... two crease edges each: 3/4 v + 1/8 (b1 + b2)).
  TriangleMesh tri;
  tri.xyz = {0, 0, 0, 8, 0, 0, 0, 8, 0};
  tri.triangles = {0, 1, 2};
  const TriangleMesh st = loop_subdivide(tri);
  CHECK(st.xyz[0] == Approx(0.125 * 8));  // 3/4 * 0 + 1/8 * (8 + 0)
  CHECK(st.xyz[1] == Approx(0.125 * 8));
  // Boundary edge point: midpoint.
  CHECK(st.xyz[3 * 3] == Approx(4));
  CHECK(st.xyz[3 * 3 + 1] == Approx(0).margin(1e-7));
}

TEST_CASE("Loop subdivision converges toward a known surface: a subdivided octahedron is nearly round", "[kernels][loop]") {
  const TriangleMesh oct = octahedron();
  const TriangleMesh s = loop_subdivide(oct, 4);
  double lo = 1e9, hi = 0;
  for (std::size_t i = 0; i < s.vertex_count(); ++i) {
    const double r = norm(load3(s.xyz.data(), i));
    lo = std::min(lo, r);
    hi = std::max(hi, r);
  }
  // The limit surface of the octahedron is a smooth, nearly spherical surface.
  CHECK(hi / lo < 1.1);
  CHECK(lo > 0.4);
  CHECK(hi < 0.7);
}

TEST_CASE("closest point on a triangle matches dense sampling", "[kernels][metrics]") {
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> U(-2, 2);
  for (int i = 0; i < 200; ++i) {
    const Vec3 a{U(rng), U(rng), U(rng)}, b{U(rng), U(rng), U(rng)}, c{U(rng), U(rng), U(rng)}, p{U(rng), U(rng), U(rng)};
    const double d = norm(closest_point_on_triangle(p, a, b, c) - p);
    double best = 1e9;
    const int n = 200;
    for (int x = 0; x <= n; ++x)
      for (int y = 0; x + y <= n; ++y) {
        const double u = double(x) / n, v = double(y) / n;
        best = std::min(best, norm(a * (1 - u - v) + b * u + c * v - p));
      }
    CHECK(d <= best + 1e-9);
    CHECK(d >= best - 0.05);
  }
  // Degenerate triangle (collinear): distance to the segment.
  CHECK(norm(closest_point_on_triangle({0, 1, 0}, {0, 0, 0}, {1, 0, 0}, {2, 0, 0}) - Vec3{0, 0, 0}) < 1e-12);
}

TEST_CASE("mesh statistics count degenerate, duplicate, boundary and non-manifold elements", "[kernels][stats]") {
  TriangleMesh m;
  m.xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 0, 5, 5, 5};  // vertex 4 duplicates 1; 5 unused
  m.triangles = {0, 1, 2, 0, 2, 3, 0, 3, 1, 1, 2, 3, 0, 1, 3,   // edges (1,3) and (0,3) x3, (0,1) x3 here...
                 0, 1, 4};                                      // ...and x4 with this one, of zero area (1 and 4 coincide)
  // By index: (0,1) x4, (0,3) x3, (1,3) x3 are non-manifold; (0,2), (1,2), (2,3) are shared by
  // two faces; (1,4) and (0,4) by one.
  const MeshStats s = mesh_stats(m.xyz, m.triangles);
  CHECK(s.duplicate_vertices == 1);
  CHECK(s.unreferenced_vertices == 1);
  CHECK(s.degenerate_triangles == 1);
  CHECK(s.non_manifold_edges == 3);
  CHECK(s.boundary_edges == 2);
}

TEST_CASE("border extension adds a strip on every boundary edge and leaves closed meshes alone", "[kernels][border]") {
  const TriangleMesh g = plane_grid(5);  // 4x4 cells, 16 boundary edges
  BorderExtension rep;
  const TriangleMesh x = extend_border(g, 1.0, 1, &rep);
  CHECK(rep.boundary_edges == 16);
  CHECK(rep.added_vertices == 16);
  CHECK(rep.added_triangles == 32);
  CHECK(x.triangle_count() == g.triangle_count() + 32);
  // The old border is now interior: the only boundary is the new outer ring.
  const MeshStats s = mesh_stats(x.xyz, x.triangles);
  CHECK(s.boundary_edges == 16);
  CHECK(s.non_manifold_edges == 0);
  // New vertices are outside the old square, in its plane.
  for (std::size_t i = g.vertex_count(); i < x.vertex_count(); ++i) {
    const float px = x.xyz[3 * i], py = x.xyz[3 * i + 1];
    CHECK((px < 0 || px > 4 || py < 0 || py > 4));
    CHECK(x.xyz[3 * i + 2] == Approx(0.5 * px + 0.25 * py).margin(1e-4));
  }
  const TriangleMesh oct = octahedron();
  CHECK(extend_border(oct, 1.0).triangles == oct.triangles);
}
