// Closest-point queries through Embree, bounded searches in Morton order.
#include "engine/spatial/surface_query.hpp"

#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cmath>

#include "engine/parallel.hpp"
#include "engine/spatial/triangle_scene.hpp"
#include "kernels/metrics.hpp"

namespace dermis {

struct SurfaceQuery::Impl {
  const TriangleMesh& mesh;
  std::unique_ptr<TriangleScene> own;
  const TriangleScene* scene;
  explicit Impl(const TriangleMesh& m) : mesh(m), own(std::make_unique<TriangleScene>(m)), scene(own.get()) {}
  Impl(const TriangleMesh& m, const TriangleScene& s) : mesh(m), scene(&s) {}
};

namespace {
// Interleaves the low 21 bits of x, y, z (a Morton code).
std::uint64_t morton3(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  const auto spread = [](std::uint64_t v) {
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffULL;
    v = (v | v << 16) & 0x1f0000ff0000ffULL;
    v = (v | v << 8) & 0x100f00f00f00f00fULL;
    v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
    v = (v | v << 2) & 0x1249249249249249ULL;
    return v;
  };
  return spread(x) | spread(y) << 1 | spread(z) << 2;
}

}  // namespace

std::vector<std::uint32_t> morton_order(const float* xyz, const std::vector<std::uint32_t>& ids) {
  const std::size_t n = ids.size();
  Box3 box;
  for (std::uint32_t i : ids) box.extend(xyz + 3 * std::size_t(i));
  double scale = 0;
  for (int k = 0; k < 3; ++k) scale = std::max(scale, double(box.hi[k]) - box.lo[k]);
  const double q = scale > 0 ? double((1u << 21) - 1) / scale : 0;
  std::vector<std::uint64_t> code(n);
  parallel_for(n, 8192, [&](const IndexRange& r) {
    for (std::size_t k = r.begin(); k < r.end(); ++k) {
      const float* p = xyz + 3 * std::size_t(ids[k]);
      std::uint32_t c[3];
      for (int j = 0; j < 3; ++j) c[j] = static_cast<std::uint32_t>(std::clamp((double(p[j]) - box.lo[j]) * q, 0.0, double((1u << 21) - 1)));
      code[k] = morton3(c[0], c[1], c[2]);
    }
  });
  std::vector<std::uint32_t> order(n);
  for (std::size_t k = 0; k < n; ++k) order[k] = static_cast<std::uint32_t>(k);
  tbb::parallel_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return code[a] < code[b] || (code[a] == code[b] && a < b); });
  return order;
}

namespace {

struct QueryState {
  const TriangleMesh* mesh;
  Vec3 p;
  double best = std::numeric_limits<double>::infinity();
  TriangleIndex triangle = kNoTriangle;
  Vec3 closest;
  double pad = 0;  // absolute margin of the search radius: the float rounding of the query point
};

double pad_of(const Vec3& p) { return 1e-6 * std::max({std::fabs(p.x), std::fabs(p.y), std::fabs(p.z), 1e-30}); }

bool closest_point_callback(RTCPointQueryFunctionArguments* args) {
  QueryState* q = static_cast<QueryState*>(args->userPtr);
  const VertexIndex* t = q->mesh->triangles.data() + 3 * std::size_t(args->primID);
  const float* X = q->mesh->xyz.data();
  const Vec3 c = closest_point_on_triangle(q->p, load3(X, t[0]), load3(X, t[1]), load3(X, t[2]));
  const double d = norm(c - q->p);
  // The nearest triangle, the lowest index among equally near ones: whatever order the BVH
  // visits them in and whatever bound the search starts from. The radius keeps a margin above d
  // so that no equally near triangle is culled by float rounding.
  if (d < q->best || (d == q->best && args->primID < q->triangle)) {
    q->best = d;
    q->triangle = args->primID;
    q->closest = c;
    args->query->radius = static_cast<float>(d * (1 + 1e-5) + q->pad);
    return true;
  }
  return false;
}
}  // namespace

SurfaceQuery::SurfaceQuery(const TriangleMesh& mesh) : impl_(new Impl(mesh)) {}
SurfaceQuery::SurfaceQuery(const TriangleMesh& mesh, const TriangleScene& scene) : impl_(new Impl(mesh, scene)) {}

SurfaceQuery::~SurfaceQuery() = default;

double SurfaceQuery::distance(const Vec3& p, TriangleIndex* triangle) const {
  Vec3 closest;
  return distance_within(p, std::numeric_limits<double>::infinity(), &closest, triangle);
}

double SurfaceQuery::distance_within(const Vec3& p, double bound, Vec3* closest, TriangleIndex* triangle) const {
  QueryState st{&impl_->mesh, p, std::numeric_limits<double>::infinity(), kNoTriangle, Vec3{}, pad_of(p)};
  RTCPointQuery q;
  q.x = static_cast<float>(p.x);
  q.y = static_cast<float>(p.y);
  q.z = static_cast<float>(p.z);
  q.time = 0;
  // Padded for the float rounding of the query point and of Embree's bounds.
  q.radius = std::isfinite(bound) ? static_cast<float>(bound * (1 + 1e-5) + st.pad) : std::numeric_limits<float>::infinity();
  RTCPointQueryContext ctx;
  rtcInitPointQueryContext(&ctx);
  rtcPointQuery(impl_->scene->get(), &q, &ctx, closest_point_callback, &st);
  if (st.triangle == kNoTriangle && std::isfinite(bound)) return distance_within(p, std::numeric_limits<double>::infinity(), closest, triangle);
  *closest = st.closest;
  if (triangle) *triangle = st.triangle;
  return st.best;
}

void SurfaceQuery::nearest_triangles(const float* xyz, const std::vector<std::uint32_t>& ids, TriangleIndex* out) const {
  const std::vector<std::uint32_t> order = morton_order(xyz, ids);
  parallel_for(order.size(), 1024, [&](const IndexRange& r) {
    Vec3 last;
    bool have = false;
    for (std::size_t k = r.begin(); k < r.end(); ++k) {
      const Vec3 p = load3(xyz, ids[order[k]]);
      TriangleIndex t = kNoTriangle;
      distance_within(p, have ? norm(p - last) : std::numeric_limits<double>::infinity(), &last, &t);
      out[order[k]] = t;
      have = t != kNoTriangle;
    }
  });
}

void SurfaceQuery::distances(const float* xyz, std::size_t n, double* out) const {
  parallel_for(n, 1024, [&](const IndexRange& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) out[i] = distance(load3(xyz, i));
  });
}

}  // namespace dermis
