// The Embree scene over one triangle mesh.
#include "engine/spatial/triangle_scene.hpp"

#include <stdexcept>

namespace dermis {

TriangleScene::TriangleScene(const TriangleMesh& mesh) {
  device_ = rtcNewDevice("verbose=0");
  if (!device_) throw std::runtime_error("Embree: cannot create a device");
  scene_ = rtcNewScene(device_);
  rtcSetSceneBuildQuality(scene_, RTC_BUILD_QUALITY_MEDIUM);
  // Watertight ray tests: without it a ray along an edge two triangles share can pass between
  // them, a pin-hole in a picture that reads as a crack in the mesh.
  rtcSetSceneFlags(scene_, RTC_SCENE_FLAG_ROBUST);
  if (mesh.triangle_count() > 0) {
    padded_.assign(mesh.xyz.begin(), mesh.xyz.end());
    padded_.push_back(0);
    RTCGeometry g = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, padded_.data(), 0, 12, mesh.vertex_count());
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, mesh.triangles.data(), 0, 12, mesh.triangle_count());
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene_, g);
    rtcReleaseGeometry(g);
  }
  rtcCommitScene(scene_);
}

TriangleScene::~TriangleScene() {
  if (scene_) rtcReleaseScene(scene_);
  if (device_) rtcReleaseDevice(device_);
}

}  // namespace dermis
