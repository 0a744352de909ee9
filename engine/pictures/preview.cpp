// Preview pictures: meshes read, distances to a reference, Metro footers, PNG.
#include "engine/pictures/preview.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include "engine/spatial/compare.hpp"
#include "engine/spatial/surface_query.hpp"
#include "formats/error.hpp"
#include "formats/landmarks.hpp"
#include "formats/mesh_io.hpp"

namespace dermis {

HeatRange parse_heat_range(const std::string& text) {
  HeatRange r;
  if (text == "auto") return r;
  try {
    std::size_t used = 0;
    const bool pct = !text.empty() && text.back() == '%';
    const std::string num = pct ? text.substr(0, text.size() - 1) : text;
    r.value = std::stod(num, &used);
    if (used != num.size() || !(r.value > 0) || !std::isfinite(r.value)) throw std::invalid_argument("");
    r.kind = pct ? HeatRange::Kind::kPercentOfDiagonal : HeatRange::Kind::kAbsolute;
  } catch (const std::exception&) {
    throw SettingsError("--range", "'" + text + "' is not auto, a positive distance or N%");
  }
  return r;
}

void parse_image_size(const std::string& text, int* width, int* height) {
  int w = 0, h = 0;
  char x = 0;
  std::istringstream in(text);
  if (!(in >> w >> x >> h) || x != 'x' || !in.eof() || w < 1 || h < 1 || w > 16384 || h > 16384)
    throw SettingsError("--size", "'" + text + "' is not WxH with 1..16384 per side");
  *width = w;
  *height = h;
}

namespace {

TriangleMesh read_drawable(const std::string& path, const char* what) {
  TriangleMesh m = read_valid_mesh(path);
  if (m.triangle_count() == 0) throw InputError(path, "", what);
  return m;
}

std::string metro_line(const std::string& mesh, const char* dir, const DistanceStats& st, double diag) {
  char b[320];
  std::snprintf(b, sizeof b, "%s %s: mean %.4g (%.4g%%)  RMS %.4g (%.4g%%)  max %.4g (%.4g%%)", mesh.c_str(), dir, st.mean(),
                100 * st.mean() / diag, st.rms(), 100 * st.rms() / diag, st.max, 100 * st.max / diag);
  return b;
}

std::string base_name(const std::string& p) { return std::filesystem::path(p).filename().string(); }

}  // namespace

PreviewReport preview(const PreviewSettings& s) {
  std::vector<std::string> inputs = s.meshes;
  if (!s.against.empty()) inputs.push_back(s.against);
  for (const std::string& in : inputs)
    if (std::filesystem::exists(in) && std::filesystem::exists(s.output_path) && std::filesystem::equivalent(in, s.output_path))
      throw WriteError("refusing to overwrite the input " + in);
  Picture pic;
  pic.width = s.width;
  pic.height = s.height;
  pic.views = s.views.empty() ? std::vector<View>{parse_view("front")} : s.views;
  pic.camera = s.camera;
  pic.same_frame = s.same_frame;
  std::vector<Vec3> points;
  if (!s.landmarks_path.empty())
    for (const Landmark& l : read_landmarks(s.landmarks_path)) points.push_back(l.position);
  std::vector<TriangleMesh> meshes;
  for (const std::string& path : s.meshes) meshes.push_back(read_drawable(path, "the mesh has no triangles to draw"));
  PreviewReport rep;
  TriangleMesh ref;
  std::vector<std::vector<float>> values(meshes.size());
  if (!s.against.empty()) {
    ref = read_drawable(s.against, "the reference has no triangles");
    const double ref_diag = bounding_box(ref.xyz).diagonal();
    const SurfaceQuery q(ref);
    std::vector<float> all;
    for (std::size_t k = 0; k < meshes.size(); ++k) {
      std::vector<double> d(meshes[k].vertex_count());
      q.distances(meshes[k].xyz.data(), d.size(), d.data());
      values[k].assign(d.begin(), d.end());
      all.insert(all.end(), values[k].begin(), values[k].end());
      const CompareReport c = compare_meshes(meshes[k], ref);
      pic.footer.push_back(metro_line(s.meshes[k], "-> reference", c.a_to_b, ref_diag));
      pic.footer.push_back(metro_line(s.meshes[k], "<- reference", c.b_to_a, ref_diag));
      rep.metro.push_back({s.meshes[k], c.a_to_b, c.b_to_a, c.hausdorff(), ref_diag});
    }
    switch (s.range.kind) {
      // At least 1e-9 of the diagonal (as the report's): an exact rebuild's distances are all
      // zero or rounding, and a scale of 0 .. 1e-30 would say nothing.
      case HeatRange::Kind::kAuto: rep.range = std::max(auto_range(all, s.percentile), 1e-9 * ref_diag); break;
      case HeatRange::Kind::kAbsolute: rep.range = s.range.value; break;
      case HeatRange::Kind::kPercentOfDiagonal: rep.range = s.range.value * ref_diag / 100; break;
    }
    pic.relative_to = ref_diag;
    char hd[96];
    std::snprintf(hd, sizeof hd, "colour scale 0 .. %.4g (%.3g%% of the reference diagonal)", rep.range, 100 * rep.range / ref_diag);
    pic.footer.push_back(hd);
  }
  if (!s.against.empty() && s.compare) pic.layers.push_back({&ref, nullptr, 1, base_name(s.against)});
  for (std::size_t k = 0; k < meshes.size(); ++k) {
    if (s.against.empty() || s.compare) pic.layers.push_back({&meshes[k], nullptr, 1, base_name(s.meshes[k])});
    if (!s.against.empty()) pic.layers.push_back({&meshes[k], &values[k], rep.range, "distance of " + base_name(s.meshes[k])});
  }
  for (Layer& l : pic.layers)
    if (!points.empty()) l.points = &points;
  if (!points.empty()) pic.footer.push_back(std::to_string(points.size()) + " feature points of " + base_name(s.landmarks_path) + " (ring: hidden by the surface)");
  rep.landmarks = points.size();
  Image img;
  try {
    img = render_picture(pic);
  } catch (const std::invalid_argument& e) {
    throw InputError(s.meshes.front(), "", e.what());
  }
  write_png(s.output_path, img);
  rep.width = img.width;
  rep.height = img.height;
  rep.panels = pic.layers.size();
  for (const View& v : pic.views) rep.views.push_back(v.name);
  for (std::size_t k = 0; k < meshes.size(); ++k) rep.meshes.push_back({s.meshes[k], meshes[k].vertex_count(), meshes[k].triangle_count()});
  if (!s.against.empty()) rep.meshes.push_back({s.against, ref.vertex_count(), ref.triangle_count()});
  rep.first_vertices = meshes.front().vertex_count();
  rep.first_triangles = meshes.front().triangle_count();
  rep.footer = pic.footer;
  return rep;
}

}  // namespace dermis
