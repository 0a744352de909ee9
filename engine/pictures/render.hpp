// Headless pictures: CPU ray casting through Embree, a headlight, heat maps, labels, PNG.
//
// A view is an azimuth and an elevation in the model's frame (up, forward = where the face looks,
// lateral = up x forward): front (0, 0) looks at the face, side (90, 0) from +lateral, iso
// (45, 20) is the three-quarter view. The camera is perspective (30 degree vertical field), aimed
// at the bounding-box center from far enough to frame the whole bounding sphere, unless an eye
// position is given (which must lie outside the bounding box). Shading: interpolated vertex
// normals lit from the eye. Heat maps: per-vertex values interpolated across each triangle,
// coloured by viridis over [0, max]; values above max saturate.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "kernels/loop_subdivision.hpp"

namespace dermis {

struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  // 3 bytes per pixel, rows top to bottom
  Image() = default;
  Image(int w, int h, std::uint8_t grey = 255) : width(w), height(h), rgb(std::size_t(w) * h * 3, grey) {}
  std::uint8_t* at(int x, int y) { return rgb.data() + (std::size_t(y) * width + x) * 3; }
  const std::uint8_t* at(int x, int y) const { return rgb.data() + (std::size_t(y) * width + x) * 3; }
};

struct View {
  std::string name;
  double azimuth = 0, elevation = 0;  // degrees
};
// "front", "side", "iso" (or "three-quarter"), or "AZ,EL" in degrees. Throws std::invalid_argument.
View parse_view(const std::string& text);

struct Camera {
  Vec3 up{0, 1, 0}, forward{0, 0, 1};  // the model's frame
  std::optional<Vec3> eye;             // explicit eye position (aimed at the bbox center)
  std::optional<Box3> frame;           // the box to frame instead of the mesh's own
  double fov_degrees = 30;
};

// One mesh in a picture: its triangles, and optionally one value per vertex for a heat map.
struct Layer {
  const TriangleMesh* mesh = nullptr;
  const std::vector<float>* values = nullptr;  // per vertex; null: plain grey
  double max_value = 1;                        // colour scale [0, max_value]
  std::string label;
  const std::vector<Vec3>* points = nullptr;   // drawn as discs (feature points); may be null
};

struct RenderedView {
  Image image;
  std::vector<float> value;  // per pixel: the interpolated value (NaN where no surface or no values)
  std::size_t hits = 0;      // pixels showing the surface
};

// Renders one layer from one view into a w x h image. Throws std::invalid_argument for an empty
// mesh, an eye inside the bounding box, or a size outside 1..16384.
RenderedView render_view(const Layer& layer, const View& view, const Camera& camera, int width, int height);

// viridis at t in [0, 1].
void viridis(double t, std::uint8_t rgb[3]);

// Text (DejaVu Sans through stb_truetype, anti-aliased; stb_easy_font without the font file):
// draws `text` with its top-left corner at (x, y); returns its width. Scale 1: 14 px, 2: 19 px.
int draw_text(Image* img, int x, int y, const std::string& text, int scale = 2, const std::uint8_t rgb[3] = nullptr);
int text_height(int scale = 2);
int text_width(const std::string& text, int scale = 2);
// `text`, or its longest start that fits `width` pixels followed by "...".
std::string fit_text(const std::string& text, int width, int scale = 2);
void blit(Image* dst, const Image& src, int x, int y);
// A vertical colour bar (viridis, 0 at the bottom) with `ticks` labels from `labels`.
void draw_colour_bar(Image* img, int x, int y, int w, int h, const std::vector<std::string>& labels);

// A picture of several layers side by side (columns) from several views (rows), each cell labelled
// with its layer's label, triangle count and view; a colour bar when a layer has values; `footer`
// lines of text under it. The whole picture is width x height.
struct Picture {
  std::vector<Layer> layers;
  std::vector<View> views;
  Camera camera;
  int width = 1200, height = 800;
  std::vector<std::string> footer;
  std::string value_unit;            // label suffix of the colour bar
  double relative_to = 0;            // > 0: colour-bar labels also in % of this length
  bool same_frame = true;            // every panel framed on the union of the layers' boxes
};
Image render_picture(const Picture& p);

// PNG bytes of an image (stb_image_write), and the file written atomically.
std::vector<std::uint8_t> encode_png(const Image& img);
void write_png(const std::string& path, const Image& img);
// Decodes a PNG (stb_image) to RGB; throws InputError naming the file.
Image read_png(const std::string& path);

// The heat-map range: the q-quantile (0.99 by default) of the values, or 1e-30 when all are zero.
double auto_range(const std::vector<float>& values, double q = 0.99);

}  // namespace dermis
