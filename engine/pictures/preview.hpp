// `dermis preview`: meshes read, optionally coloured by their distance to a reference (exact
// point queries at full resolution), laid out side by side (engine/pictures/render.hpp), with
// the Metro figures both ways and the colour scale in the footer, written as PNG.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "engine/pictures/render.hpp"
#include "kernels/metrics.hpp"

namespace dermis {

// The heat map's maximum: the `percentile` of the distances (auto), an absolute distance, or a
// percentage of the reference's diagonal.
struct HeatRange {
  enum class Kind { kAuto, kAbsolute, kPercentOfDiagonal } kind = Kind::kAuto;
  double value = 0;
};
// "auto", a positive distance, or "N%". Throws SettingsError("--range").
HeatRange parse_heat_range(const std::string& text);
// "WxH" with 1..16384 per side. Throws SettingsError("--size").
void parse_image_size(const std::string& text, int* width, int* height);

struct PreviewSettings {
  std::vector<std::string> meshes;  // drawn side by side
  std::string output_path;          // .png
  std::vector<View> views;          // rows; empty: front
  int width = 1200, height = 800;
  std::string against;  // reference mesh; empty: plain shading
  HeatRange range;
  double percentile = 0.99;
  bool compare = false;  // with `against`: panels reference | mesh | error
  Camera camera;
  bool same_frame = true;       // panels share one frame (the union of their boxes)
  std::string landmarks_path;   // feature points (name,x,y,z CSV or .pp) drawn on every panel
};

// The Metro figures of one mesh against the reference.
struct PreviewMetro {
  std::string mesh;
  DistanceStats to_reference, from_reference;
  double hausdorff = 0, reference_diagonal = 0;
};

struct PreviewReport {
  int width = 0, height = 0;
  std::size_t panels = 0;
  std::vector<std::string> views;
  std::size_t first_vertices = 0, first_triangles = 0;  // of the first mesh
  struct Mesh {
    std::string path;
    std::size_t vertices = 0, triangles = 0;
  };
  std::vector<Mesh> meshes;  // every mesh drawn, in order (the reference last, when given)
  double range = 0;                                      // 0 without a reference
  std::vector<PreviewMetro> metro;
  std::vector<std::string> footer;  // the lines under the picture
  std::size_t landmarks = 0;        // points drawn
};

// Throws InputError (a mesh), SettingsError (size, view, camera), WriteError.
PreviewReport preview(const PreviewSettings& s);

}  // namespace dermis
