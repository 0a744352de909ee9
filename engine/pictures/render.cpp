// CPU ray casting through Embree, shading, heat maps, text and PNG.
#include "engine/pictures/render.hpp"


#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "engine/parallel.hpp"
#include "engine/spatial/triangle_scene.hpp"
#include "formats/atomic_file.hpp"
#include "formats/error.hpp"
#include "formats/text.hpp"
#include "kernels/normals.hpp"

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wsign-compare"
#include <stb_easy_font.h>
#include <stb_truetype.h>
#include <stb_image.h>
#include <stb_image_write.h>
#pragma GCC diagnostic pop

namespace dermis {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr int kMaxSide = 16384;
const std::uint8_t kBackground = 246;
const std::uint8_t kInk[3] = {30, 30, 30};

void check_size(int w, int h) {
  if (w < 1 || h < 1 || w > kMaxSide || h > kMaxSide)
    throw SettingsError("--size", "image size " + std::to_string(w) + "x" + std::to_string(h) + " is outside 1.." +
                                std::to_string(kMaxSide) + " per side");
}
}  // namespace

View parse_view(const std::string& text) {
  if (text == "front") return {"front", 0, 0};
  if (text == "side") return {"side", 90, 0};
  if (text == "iso" || text == "three-quarter") return {"three-quarter", 45, 20};
  const std::size_t comma = text.find(',');
  if (comma != std::string::npos) {
    try {
      std::size_t used_a = 0, used_e = 0;
      const std::string a = text.substr(0, comma), e = text.substr(comma + 1);
      const double az = std::stod(a, &used_a), el = std::stod(e, &used_e);
      if (used_a == a.size() && used_e == e.size() && std::isfinite(az) && std::isfinite(el) && std::fabs(el) <= 90)
        return {"az " + a + ", el " + e, az, el};
    } catch (const std::exception&) {
    }
  }
  throw SettingsError("--view", "unknown view '" + text + "' (front, side, iso, or AZ,EL in degrees with |EL| <= 90)");
}

void viridis(double t, std::uint8_t rgb[3]) {
  static const std::uint8_t kTable[11][3] = {{68, 1, 84},    {72, 36, 117},  {65, 68, 135},  {53, 95, 141},
                                             {42, 120, 142}, {33, 145, 140}, {34, 168, 132}, {68, 191, 112},
                                             {122, 209, 81}, {189, 223, 38}, {253, 231, 37}};
  if (!(t > 0)) t = 0;
  if (t > 1) t = 1;
  const double x = t * 10;
  const int i = std::min(9, static_cast<int>(x));
  const double f = x - i;
  for (int k = 0; k < 3; ++k) rgb[k] = static_cast<std::uint8_t>(std::lround(kTable[i][k] * (1 - f) + kTable[i + 1][k] * f));
}

namespace {

// Feature points as discs: filled where the point is the nearest surface along its ray (within
// a thousandth of its distance), a ring where the surface hides it.
void draw_points(Image* img, const std::vector<Vec3>& points, const TriangleScene& scene, const Vec3& eye, const Vec3& w,
                 const Vec3& right, const Vec3& vup, double th, double aspect) {
  const std::uint8_t fill[3] = {225, 35, 35}, edge[3] = {60, 0, 0};
  const int radius = std::max(3, std::min(img->width, img->height) / 160);
  for (const Vec3& q : points) {
    const Vec3 rel = q - eye;
    const double depth = dot(rel, w), dist = norm(rel);
    if (!(depth > 0)) continue;
    const double px = dot(rel, right) / depth, py = dot(rel, vup) / depth;
    const double fx = (px / (th * aspect) + 1) / 2 * img->width - 0.5, fy = (1 - py / th) / 2 * img->height - 0.5;
    const RTCRayHit rh = intersect(scene.get(), eye, rel * (1.0 / dist), std::numeric_limits<float>::infinity());
    const bool visible = rh.hit.geomID == RTC_INVALID_GEOMETRY_ID || double(rh.ray.tfar) >= dist * (1 - 1e-3);
    const int cx = static_cast<int>(std::lround(fx)), cy = static_cast<int>(std::lround(fy));
    for (int yy = cy - radius - 1; yy <= cy + radius + 1; ++yy)
      for (int xx = cx - radius - 1; xx <= cx + radius + 1; ++xx) {
        if (xx < 0 || yy < 0 || xx >= img->width || yy >= img->height) continue;
        const double r = std::hypot(xx - fx, yy - fy);
        if (r > radius + 0.5) continue;
        const bool rim = r > radius - 1.0;
        if (!visible && !rim) continue;
        std::memcpy(img->at(xx, yy), rim ? edge : fill, 3);
      }
  }
}

}  // namespace

RenderedView render_view(const Layer& layer, const View& view, const Camera& camera, int width, int height) {
  check_size(width, height);
  const TriangleMesh& m = *layer.mesh;
  if (m.triangle_count() == 0) throw std::invalid_argument("the mesh has no triangles to draw");
  if (layer.values && layer.values->size() != m.vertex_count())
    throw std::invalid_argument("heat-map values: " + std::to_string(layer.values->size()) + " for " + std::to_string(m.vertex_count()) + " vertices");
  Box3 box;
  for (VertexIndex v : m.triangles) box.extend(m.xyz.data() + 3 * std::size_t(v));
  if (camera.frame) box = *camera.frame;
  const Vec3 c{0.5 * (double(box.lo[0]) + box.hi[0]), 0.5 * (double(box.lo[1]) + box.hi[1]), 0.5 * (double(box.lo[2]) + box.hi[2])};
  const double radius = 0.5 * box.diagonal();
  if (!(radius > 0)) throw std::invalid_argument("the mesh is a single point: nothing to frame");
  const Vec3 up = normalized(camera.up), fwd0 = camera.forward - up * dot(camera.forward, up);
  if (norm(fwd0) < 1e-9) throw SettingsError("--up", "--up and --forward must not be parallel");
  const Vec3 fwd = normalized(fwd0), lat = cross(up, fwd);
  const double half = 0.5 * camera.fov_degrees * kPi / 180;
  Vec3 eye;
  if (camera.eye) {
    eye = *camera.eye;
    const float e[3] = {float(eye.x), float(eye.y), float(eye.z)};
    if (box.contains(e))
      throw SettingsError("--camera", "the camera at (" + std::to_string(eye.x) + ", " + std::to_string(eye.y) + ", " +
                                  std::to_string(eye.z) + ") is inside the mesh's bounding box");
  } else {
    // Aimed at the bbox center from where the eight corners of the box just fit the frame.
    const double az = view.azimuth * kPi / 180, el = view.elevation * kPi / 180;
    const Vec3 d = (fwd * std::cos(az) + lat * std::sin(az)) * std::cos(el) + up * std::sin(el);
    const Vec3 vw = d * -1.0;
    Vec3 r = cross(vw, up);
    if (norm(r) < 1e-9) r = lat;
    r = normalized(r);
    const Vec3 u = cross(r, vw);
    const double ty = std::tan(half), tx = ty * double(width) / double(height);
    double dist = 0;
    for (int k = 0; k < 8; ++k) {
      const Vec3 q{k & 1 ? box.hi[0] : box.lo[0], k & 2 ? box.hi[1] : box.lo[1], k & 4 ? box.hi[2] : box.lo[2]};
      const Vec3 rel = q - c;
      const double z = dot(rel, vw);
      dist = std::max({dist, std::fabs(dot(rel, r)) / tx - z, std::fabs(dot(rel, u)) / ty - z, -z + 1e-6 * radius});
    }
    eye = c + d * (1.06 * dist + 1e-3 * radius);
  }
  const Vec3 w = normalized(c - eye);
  Vec3 right = cross(w, up);
  if (norm(right) < 1e-9) right = lat;
  right = normalized(right);
  const Vec3 vup = cross(right, w);
  std::vector<float> normals(m.xyz.size());
  vertex_normals(m.xyz, m.triangles, NormalWeighting::kEqual, normals, tbb_for);
  const TriangleScene scene(m);
  RenderedView out;
  out.image = Image(width, height, kBackground);
  out.value.assign(std::size_t(width) * height, std::numeric_limits<float>::quiet_NaN());
  const double th = std::tan(half), aspect = double(width) / double(height);
  std::vector<std::size_t> row_hits(height, 0);
  parallel_each(std::size_t(height), [&](std::size_t row) {
    const int y = static_cast<int>(row);
    for (int x = 0; x < width; ++x) {
      const double px = (2 * (x + 0.5) / width - 1) * th * aspect, py = (1 - 2 * (y + 0.5) / height) * th;
      const Vec3 dir = normalized(w + right * px + vup * py);
      const RTCRayHit rh = intersect(scene.get(), eye, dir, std::numeric_limits<float>::infinity());
      if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
      ++row_hits[y];
      const VertexIndex* f = m.triangles.data() + 3 * std::size_t(rh.hit.primID);
      const double b1 = rh.hit.u, b2 = rh.hit.v, b0 = 1 - b1 - b2;
      Vec3 n = load3(normals.data(), f[0]) * b0 + load3(normals.data(), f[1]) * b1 + load3(normals.data(), f[2]) * b2;
      if (norm(n) < 1e-12) n = Vec3{rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z};
      const double lambert = norm(n) > 0 ? std::fabs(dot(normalized(n), dir)) : 1.0;
      std::uint8_t* p = out.image.at(x, y);
      if (layer.values) {
        const float* v = layer.values->data();
        const double value = v[f[0]] * b0 + v[f[1]] * b1 + v[f[2]] * b2;
        out.value[std::size_t(y) * width + x] = float(value);
        std::uint8_t rgb[3];
        viridis(layer.max_value > 0 ? value / layer.max_value : 0, rgb);
        const double s = 0.55 + 0.45 * lambert;
        for (int k = 0; k < 3; ++k) p[k] = static_cast<std::uint8_t>(std::lround(rgb[k] * s));
      } else {
        const double s = 0.12 + 0.88 * lambert;
        p[0] = static_cast<std::uint8_t>(std::lround(205 * s));
        p[1] = static_cast<std::uint8_t>(std::lround(200 * s));
        p[2] = static_cast<std::uint8_t>(std::lround(192 * s));
      }
    }
  });
  for (std::size_t h : row_hits) out.hits += h;
  if (layer.points) draw_points(&out.image, *layer.points, scene, eye, w, right, vup, th, aspect);
  return out;
}

namespace {

// DejaVu Sans (Debian's fonts-dejavu-core) through stb_truetype, anti-aliased; without the font
// file, stb_easy_font's 5x7 pixels scaled.
constexpr const char* kFontPath = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

struct Font {
  std::vector<unsigned char> ttf;
  stbtt_fontinfo info{};
  bool ok = false;
};

const Font& font() {
  static const Font f = [] {
    Font r;
    std::FILE* in = std::fopen(kFontPath, "rb");
    if (!in) return r;
    unsigned char buf[1 << 16];
    std::size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, in)) > 0) r.ttf.insert(r.ttf.end(), buf, buf + n);
    std::fclose(in);
    r.ok = !r.ttf.empty() && stbtt_InitFont(&r.info, r.ttf.data(), stbtt_GetFontOffsetForIndex(r.ttf.data(), 0)) != 0;
    return r;
  }();
  return f;
}

// Pixel height of the font at a text scale (1: footers and bar labels, 2: panel titles).
float pixel_height(int scale) { return scale <= 1 ? 14.0f : 19.0f; }

int easy_width(const std::string& text, int scale) {
  std::string t = text;
  return stb_easy_font_width(t.data()) * scale;
}

void easy_draw(Image* img, int x, int y, const std::string& text, int scale, const std::uint8_t rgb[3]) {
  std::string t = text;
  std::vector<char> buf(t.size() * 300 + 64);
  unsigned char colour[4] = {255, 255, 255, 255};
  const int quads = stb_easy_font_print(0, 0, t.data(), colour, buf.data(), static_cast<int>(buf.size()));
  const float* v = reinterpret_cast<const float*>(buf.data());
  for (int q = 0; q < quads; ++q) {
    const float* a = v + q * 16;  // 4 vertices of x, y, z, colour (4 floats each)
    float x0 = a[0], y0 = a[1], x1 = a[0], y1 = a[1];
    for (int k = 1; k < 4; ++k) {
      x0 = std::min(x0, a[4 * k]);
      x1 = std::max(x1, a[4 * k]);
      y0 = std::min(y0, a[4 * k + 1]);
      y1 = std::max(y1, a[4 * k + 1]);
    }
    const float sc = static_cast<float>(scale);
    for (int yy = y + int(y0 * sc); yy < y + int(y1 * sc); ++yy)
      for (int xx = x + int(x0 * sc); xx < x + int(x1 * sc); ++xx)
        if (xx >= 0 && yy >= 0 && xx < img->width && yy < img->height) std::memcpy(img->at(xx, yy), rgb, 3);
  }
}

}  // namespace

int text_height(int scale) {
  if (!font().ok) return 9 * scale;
  return static_cast<int>(std::ceil(pixel_height(scale) * 1.2f));
}

int text_width(const std::string& text, int scale) {
  const Font& f = font();
  if (!f.ok) return easy_width(text, scale);
  const float sc = stbtt_ScaleForPixelHeight(&f.info, pixel_height(scale));
  float x = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    int advance = 0, bearing = 0;
    stbtt_GetCodepointHMetrics(&f.info, static_cast<unsigned char>(text[i]), &advance, &bearing);
    x += static_cast<float>(advance) * sc;
    if (i + 1 < text.size())
      x += sc * static_cast<float>(stbtt_GetCodepointKernAdvance(&f.info, static_cast<unsigned char>(text[i]), static_cast<unsigned char>(text[i + 1])));
  }
  return static_cast<int>(std::ceil(x));
}

int draw_text(Image* img, int x, int y, const std::string& text, int scale, const std::uint8_t rgb[3]) {
  if (!rgb) rgb = kInk;
  const Font& f = font();
  if (!f.ok) {
    easy_draw(img, x, y, text, scale, rgb);
    return easy_width(text, scale);
  }
  const float sc = stbtt_ScaleForPixelHeight(&f.info, pixel_height(scale));
  int ascent = 0, descent = 0, gap = 0;
  stbtt_GetFontVMetrics(&f.info, &ascent, &descent, &gap);
  const int baseline = y + static_cast<int>(std::lround(static_cast<float>(ascent) * sc)) + (text_height(scale) - static_cast<int>(std::lround(static_cast<float>(ascent - descent) * sc))) / 2;
  float pen = static_cast<float>(x);
  std::vector<unsigned char> glyph;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const int cp = static_cast<unsigned char>(text[i]);
    int advance = 0, bearing = 0, x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    stbtt_GetCodepointHMetrics(&f.info, cp, &advance, &bearing);
    stbtt_GetCodepointBitmapBox(&f.info, cp, sc, sc, &x0, &y0, &x1, &y1);
    const int gw = x1 - x0, gh = y1 - y0;
    if (gw > 0 && gh > 0) {
      glyph.assign(std::size_t(gw) * gh, 0);
      stbtt_MakeCodepointBitmap(&f.info, glyph.data(), gw, gh, gw, sc, sc, cp);
      const int ox = static_cast<int>(std::lround(pen)) + x0, oy = baseline + y0;
      for (int r = 0; r < gh; ++r)
        for (int c = 0; c < gw; ++c) {
          const int xx = ox + c, yy = oy + r;
          const unsigned a = glyph[std::size_t(r) * gw + c];
          if (!a || xx < 0 || yy < 0 || xx >= img->width || yy >= img->height) continue;
          std::uint8_t* px = img->at(xx, yy);
          for (int k = 0; k < 3; ++k) px[k] = static_cast<std::uint8_t>((rgb[k] * a + px[k] * (255 - a) + 127) / 255);
        }
    }
    pen += static_cast<float>(advance) * sc;
    if (i + 1 < text.size()) pen += sc * static_cast<float>(stbtt_GetCodepointKernAdvance(&f.info, cp, static_cast<unsigned char>(text[i + 1])));
  }
  return static_cast<int>(std::ceil(pen)) - x;
}

std::string fit_text(const std::string& text, int width, int scale) {
  if (text_width(text, scale) <= width) return text;
  std::string t = text;
  while (!t.empty() && text_width(t + "...", scale) > width) t.pop_back();
  return t + "...";
}

void blit(Image* dst, const Image& src, int x, int y) {
  for (int r = 0; r < src.height; ++r) {
    if (y + r < 0 || y + r >= dst->height) continue;
    for (int c = 0; c < src.width; ++c)
      if (x + c >= 0 && x + c < dst->width) std::memcpy(dst->at(x + c, y + r), src.at(c, r), 3);
  }
}

void draw_colour_bar(Image* img, int x, int y, int w, int h, const std::vector<std::string>& labels) {
  for (int r = 0; r < h; ++r) {
    std::uint8_t rgb[3];
    viridis(1.0 - double(r) / std::max(1, h - 1), rgb);
    for (int c = 0; c < w; ++c)
      if (x + c < img->width && y + r < img->height && x + c >= 0 && y + r >= 0) std::memcpy(img->at(x + c, y + r), rgb, 3);
  }
  const int n = static_cast<int>(labels.size());
  for (int i = 0; i < n; ++i) {
    const int ty = y + h - 1 - (n > 1 ? i * (h - 1) / (n - 1) : 0);
    for (int c = w; c < w + 4; ++c)
      if (x + c < img->width && ty < img->height) std::memcpy(img->at(x + c, ty), kInk, 3);
    draw_text(img, x + w + 6, std::clamp(ty - text_height(1) / 2, 0, std::max(0, img->height - text_height(1))), labels[i], 1);
  }
}

namespace {
std::string fmt(double v) { return format_number("%.3g", v); }
}  // namespace

Image render_picture(const Picture& p) {
  check_size(p.width, p.height);
  if (p.layers.empty() || p.views.empty()) throw std::invalid_argument("a picture needs at least one mesh and one view");
  const int cols = static_cast<int>(p.layers.size()), rows = static_cast<int>(p.views.size());
  bool heat = false;
  double max_value = 0;
  for (const Layer& l : p.layers)
    if (l.values) {
      heat = true;
      max_value = std::max(max_value, l.max_value);
    }
  const int th = text_height(2), label_h = th + 10;
  const int footer_h = p.footer.empty() ? 0 : int(p.footer.size()) * (text_height(1) + 5) + 10;
  // The colour bar's width: the bar, its ticks and its widest label (the top one, ">= ...").
  std::vector<std::string> bar_labels;
  if (heat)
    for (int i = 0; i <= 4; ++i) {
      const double v = max_value * i / 4.0;
      std::string s = fmt(v) + (p.value_unit.empty() ? "" : " " + p.value_unit);
      if (p.relative_to > 0) s += " (" + fmt(100 * v / p.relative_to) + "%)";
      if (i == 4) s = ">= " + s;
      bar_labels.push_back(s);
    }
  int widest = 0;
  for (const std::string& l : bar_labels) widest = std::max(widest, text_width(l, 1));
  const int bar_w = heat ? 12 + 20 + 6 + widest + 8 : 0;
  const int cell_w = (p.width - bar_w) / cols, cell_h = (p.height - footer_h) / rows - label_h;
  if (cell_w < 16 || cell_h < 16)
    throw SettingsError("--size", "image size " + std::to_string(p.width) + "x" + std::to_string(p.height) + " is too small for " +
                                std::to_string(cols) + " x " + std::to_string(rows) + " panels");
  Image img(p.width, p.height, kBackground);
  const auto label_of = [&](int r, int c) {
    const Layer& l = p.layers[c];
    return (l.label.empty() ? std::string() : l.label + " - ") + std::to_string(l.mesh->triangle_count()) + " triangles - " +
           p.views[r].name;
  };
  // One text size for every title: the full titles at 2, else at 1, else without the counts.
  int scale = 2;
  bool counts = true;
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c)
      if (text_width(label_of(r, c), 2) > cell_w - 12) scale = 1;
  for (int r = 0; r < rows && scale == 1; ++r)
    for (int c = 0; c < cols; ++c)
      if (text_width(label_of(r, c), 1) > cell_w - 12) counts = false;
  const auto title_of = [&](int r, int c) {
    if (counts) return label_of(r, c);
    const Layer& l = p.layers[c];
    return (l.label.empty() ? std::string() : l.label + " - ") + p.views[r].name;
  };
  // Panels side by side share one frame (the union of their boxes), so sizes compare.
  Camera camera = p.camera;
  if (p.same_frame && !camera.eye) {
    Box3 all;
    for (const Layer& l : p.layers)
      for (VertexIndex v : l.mesh->triangles) all.extend(l.mesh->xyz.data() + 3 * std::size_t(v));
    camera.frame = all;
  }
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      const RenderedView v = render_view(p.layers[c], p.views[r], camera, cell_w, cell_h);
      const int x0 = c * cell_w, y0 = r * (cell_h + label_h);
      blit(&img, v.image, x0, y0 + label_h);
      draw_text(&img, x0 + 6, y0 + (label_h - text_height(scale)) / 2, fit_text(title_of(r, c), cell_w - 12, scale), scale);
    }
  if (heat) {
    const int bar_h = std::max(16, p.height - footer_h - 2 * label_h);
    draw_colour_bar(&img, cols * cell_w + 12, label_h, 20, bar_h, bar_labels);
  }
  for (std::size_t i = 0; i < p.footer.size(); ++i)
    draw_text(&img, 8, p.height - footer_h + 6 + int(i) * (text_height(1) + 5), fit_text(p.footer[i], p.width - 16, 1), 1);
  return img;
}

std::vector<std::uint8_t> encode_png(const Image& img) {
  std::vector<std::uint8_t> out;
  const auto sink = [](void* ctx, void* data, int size) {
    auto* o = static_cast<std::vector<std::uint8_t>*>(ctx);
    o->insert(o->end(), static_cast<std::uint8_t*>(data), static_cast<std::uint8_t*>(data) + size);
  };
  if (!stbi_write_png_to_func(sink, &out, img.width, img.height, 3, img.rgb.data(), img.width * 3))
    throw std::runtime_error("PNG encoding failed");
  return out;
}

void write_png(const std::string& path, const Image& img) {
  const std::vector<std::uint8_t> png = encode_png(img);
  write_file_atomic(path, std::string(png.begin(), png.end()));
}

Image read_png(const std::string& path) {
  int w = 0, h = 0, n = 0;
  unsigned char* data = stbi_load(path.c_str(), &w, &h, &n, 3);
  if (!data) throw InputError(path, "", std::string("cannot decode PNG: ") + (stbi_failure_reason() ? stbi_failure_reason() : "unknown"));
  Image img(w, h);
  std::memcpy(img.rgb.data(), data, img.rgb.size());
  stbi_image_free(data);
  return img;
}

double auto_range(const std::vector<float>& values, double q) {
  std::vector<float> v;
  v.reserve(values.size());
  for (float x : values)
    if (std::isfinite(x)) v.push_back(x);
  if (v.empty()) return 1e-30;
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(q * double(v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return std::max(double(v[k]), 1e-30);
}

}  // namespace dermis
