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

}  // namespace dermis
