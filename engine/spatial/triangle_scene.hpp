// An Embree 3 scene over one triangle mesh, behind RAII: built and committed in the constructor,
// then queried from any number of threads (rtcPointQuery, rtcIntersect1).
#pragma once

#include <embree3/rtcore.h>

#include <vector>

#include "kernels/loop_subdivision.hpp"

namespace dermis {

class TriangleScene {
 public:
  // The mesh's index buffer is shared (the mesh must outlive the scene); positions are copied with
  // the padding Embree reads past the last vertex. Validate coordinates first: Embree drops
  // triangles with NaN silently. Throws std::runtime_error when Embree cannot start.
  explicit TriangleScene(const TriangleMesh& mesh);
  ~TriangleScene();
  TriangleScene(const TriangleScene&) = delete;
  TriangleScene& operator=(const TriangleScene&) = delete;
  RTCScene get() const { return scene_; }

 private:
  std::vector<float> padded_;
  RTCDevice device_ = nullptr;
  RTCScene scene_ = nullptr;
};

// Casts one ray from o along dir (up to tfar) against scene; the hit (geomID
// RTC_INVALID_GEOMETRY_ID when none) with its distance in ray.tfar.
inline RTCRayHit intersect(RTCScene scene, const Vec3& o, const Vec3& dir, float tfar) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh;
  rh.ray.org_x = float(o.x);
  rh.ray.org_y = float(o.y);
  rh.ray.org_z = float(o.z);
  rh.ray.dir_x = float(dir.x);
  rh.ray.dir_y = float(dir.y);
  rh.ray.dir_z = float(dir.z);
  rh.ray.tnear = 0;
  rh.ray.tfar = tfar;
  rh.ray.time = 0;
  rh.ray.mask = 0xffffffffu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene, &ctx, &rh);
  return rh;
}

}  // namespace dermis
