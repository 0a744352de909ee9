// Pictures (issue 4): deterministic renders, heat maps, the HTML report in headless Chromium.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "engine/face/hierarchy.hpp"
#include "engine/pictures/render.hpp"
#include "engine/pictures/report.hpp"
#include "formats/ply.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {
// The plane z = 0 over [-1, 1]^2 as an n x n grid, with an optional bump of height h at the center.
TriangleMesh grid(int n, double h) {
  TriangleMesh m;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const double x = -1 + 2.0 * i / n, y = -1 + 2.0 * j / n;
      const double z = h * std::exp(-(x * x + y * y) / 0.02);
      for (double c : {x, y, z}) m.xyz.push_back(static_cast<float>(c));
    }
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const VertexIndex a = VertexIndex(j * (n + 1) + i), b = a + 1, c = a + VertexIndex(n + 1), d = c + 1;
      for (VertexIndex v : {a, b, d, a, d, c}) m.triangles.push_back(v);
    }
  return m;
}

const char* kGolden = "golden/render_small_scan_iso.png";
Image golden_render() {
  static const TriangleMesh m = small_scan(2000);
  return render_view({&m, nullptr, 1, ""}, parse_view("iso"), Camera{}, 160, 120).image;
}
}  // namespace

TEST_CASE("a fixed camera renders the same pixels as the golden image", "[render]") {
  const Image now = golden_render();
  const Image want = read_png(test_data(kGolden));
  REQUIRE(now.width == want.width);
  REQUIRE(now.height == want.height);
  std::size_t off = 0;
  double sum = 0;
  for (std::size_t i = 0; i < now.rgb.size(); ++i) {
    const int d = std::abs(int(now.rgb[i]) - int(want.rgb[i]));
    sum += d;
    off += d > 8;
  }
  // Tolerance for another CPU's Embree build (BVH and SIMD width): a few edge pixels.
  CHECK(off <= now.rgb.size() / 200);
  CHECK(sum / double(now.rgb.size()) < 1.0);
  // Not a blank picture: the surface covers a good part of it.
  std::size_t surface = 0;
  for (int y = 0; y < now.height; ++y)
    for (int x = 0; x < now.width; ++x) surface += now.at(x, y)[0] != 246;
  CHECK(surface > std::size_t(now.width * now.height / 5));
}

TEST_CASE("a render has no pin-holes where rays meet the edges two triangles share", "[render]") {
  // A generated scan front-on: without Embree's robust (watertight) ray tests, 16 pixels of this
  // picture showed the background through the surface, dots that read as cracks in the mesh.
  const TriangleMesh m = small_scan(300000);
  const Image img = render_view({&m, nullptr, 1, ""}, parse_view("front"), Camera{}, 1500, 500).image;
  const auto background = [&](int x, int y) {
    const std::uint8_t* p = img.at(x, y);
    const std::uint8_t* b = img.at(0, img.height - 1);
    return p[0] == b[0] && p[1] == b[1] && p[2] == b[2];
  };
  std::size_t holes = 0, surface = 0;
  for (int y = 1; y + 1 < img.height; ++y)
    for (int x = 1; x + 1 < img.width; ++x) {
      surface += !background(x, y);
      holes += background(x, y) && !background(x - 1, y) && !background(x + 1, y) && !background(x, y - 1) && !background(x, y + 1);
    }
  CHECK(surface > std::size_t(img.width) * std::size_t(img.height) / 10);
  CHECK(holes == 0);
}

TEST_CASE("write the golden render", "[.generate-golden-images]") { write_png(test_data(kGolden), golden_render()); }

TEST_CASE("the heat map is zero where the meshes coincide and at its maximum on a known bump", "[render]") {
  const double h = 0.2;
  const TriangleMesh flat = grid(120, 0), bumped = grid(120, h);
  // Distance of every bumped vertex to the flat plane (exact: its height).
  std::vector<float> values(bumped.vertex_count());
  for (std::size_t i = 0; i < values.size(); ++i) values[i] = std::fabs(bumped.xyz[3 * i + 2]);
  const RenderedView v = render_view({&bumped, &values, h, ""}, parse_view("front"), Camera{}, 200, 200);
  const float center = v.value[100 * 200 + 100], corner = v.value[30 * 200 + 30];
  CHECK(center == Approx(h).epsilon(0.03));
  CHECK(corner < 1e-6);
  std::uint8_t top[3], bottom[3];
  viridis(1, top);
  viridis(0, bottom);
  // Colours: the bump's pixel is the top of the scale (yellow), flat ones the bottom (purple),
  // up to the headlight's shading (the front view sees the plane head on).
  const std::uint8_t* pc = v.image.at(100, 100);
  const std::uint8_t* pf = v.image.at(30, 30);
  for (int k = 0; k < 3; ++k) {
    CHECK(std::abs(int(pc[k]) - int(top[k])) <= 12);
    CHECK(std::abs(int(pf[k]) - int(bottom[k])) <= 3);
  }
  CHECK(auto_range(values, 1.0) == Approx(h).epsilon(1e-6));
}

TEST_CASE("preview: bad input gets a clear error and no output", "[render][cli]") {
  TempDir t;
  const std::string out = t.path("x.png");
  // An empty mesh.
  TriangleMesh empty;
  empty.xyz = {0, 0, 0, 1, 0, 0};
  write_ply(t.path("empty.ply"), empty, false, "no faces");
  RunResult r = run_dermis({"preview", t.path("empty.ply"), "-o", out});
  CHECK(r.exit_code == 3);
  CHECK(r.err.find("empty.ply") != std::string::npos);
  CHECK(r.err.find("no triangles") != std::string::npos);
  // A camera inside the mesh's bounding box.
  write_ply(t.path("grid.ply"), grid(20, 0.2), false, "grid");
  // A setting, not the scan, is wrong: exit 2, naming the option.
  r = run_dermis({"preview", t.path("grid.ply"), "-o", out, "--camera", "0", "0", "0.05"});
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("--camera") != std::string::npos);
  CHECK(r.err.find("inside the mesh's bounding box") != std::string::npos);
  // Sizes of 0 and 100000 pixels.
  for (const char* size : {"0x0", "100000x800", "1200x100000", "12x", "axb"}) {
    INFO(size);
    r = run_dermis({"preview", t.path("grid.ply"), "-o", out, "--size", size});
    CHECK(r.exit_code == 2);
    CHECK(r.err.find("--size") != std::string::npos);
  }
  r = run_dermis({"preview", t.path("grid.ply"), "-o", out, "--view", "sideways"});
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("unknown view") != std::string::npos);
  CHECK(!exists(out));
  // And a good one: a PNG of the asked size.
  r = run_dermis({"preview", t.path("grid.ply"), "-o", out, "--size", "320x200", "--view", "front", "--view", "30,10", "--json"});
  CHECK(r.exit_code == 0);
  const Image img = read_png(out);
  CHECK(img.width == 320);
  CHECK(img.height == 200);
}

TEST_CASE("report: a folder with nothing to report, or a manifest of another kind, is a clear error", "[render][report][cli]") {
  TempDir t;
  std::filesystem::create_directories(t.path("empty"));
  RunResult r = run_dermis({"report", t.path("empty")});
  CHECK(r.exit_code == 3);
  CHECK(r.err.find("neither a manifest.json nor meshes") != std::string::npos);
  std::filesystem::create_directories(t.path("other"));
  write_file(t.path("other/manifest.json"), "{\"schema\": \"something.else/1\"}");
  r = run_dermis({"report", t.path("other")});
  CHECK(r.exit_code == 3);
  CHECK(r.err.find("manifest.json") != std::string::npos);
  CHECK(r.err.find("something.else/1") != std::string::npos);
  write_file(t.path("other/manifest.json"), "{\"schema\": \"dermis.hierarchy/1\", \"scan\": ");
  r = run_dermis({"report", t.path("other")});
  CHECK(r.exit_code == 3);
  CHECK(r.err.find("not valid JSON") != std::string::npos);
  CHECK(!exists(t.path("other/report.html")));
  // A folder of meshes: a preview of each.
  std::filesystem::create_directories(t.path("meshes"));
  write_ply(t.path("meshes/a.ply"), grid(10, 0.1), false, "a");
  write_ply(t.path("meshes/b.ply"), grid(12, -0.1), false, "b");
  r = run_dermis({"report", t.path("meshes"), "--json"});
  CHECK(r.exit_code == 0);
  const std::string html = read_file(t.path("meshes/report.html"));
  CHECK(html.find("a.ply") != std::string::npos);
  CHECK(html.find("b.ply") != std::string::npos);
  // Chapter 5's manifests with a bad entry: exit 3 naming the entry, never an abort.
  const std::string huge(300, 'x');
  const struct {
    const char* json;
    const char* names;
  } bad[] = {
      {R"({"schema": "dermis.center/1", "members": "a", "levels": {}})", "members"},
      {R"({"schema": "dermis.center/1", "members": [3], "levels": {}})", "members[0]"},
      {R"({"schema": "dermis.center/1", "members": ["a"], "levels": {"feature_based": {"file": 1}}})", "levels.feature_based.file"},
      {R"({"schema": "dermis.exaggerate/1", "person": "p", "center": "c", "factor": "x", "files": {}})", "factor"},
      {R"({"schema": "dermis.exaggerate/1", "person": "p", "center": "c", "factor": 1, "files": {"level": "l.ply"}, "level": "top", "max_move": 1})",
       "level"},
      {R"({"schema": "dermis.exaggerate-detail/1", "person": "p", "center": "c", "factor": 1, "files": {"model": "m.ply"}, "detail": "D_X"})",
       "detail"},
      {R"({"schema": "dermis.exaggerate/1", "person": ")" "/nonexistent" R"(", "center": "c", "factor": 1, "files": {"level": "l.ply"}, "level": "low", "max_move": 1})",
       "person"},
  };
  for (const auto& b : bad) {
    INFO(b.json);
    write_file(t.path("other/manifest.json"), b.json);
    r = run_dermis({"report", t.path("other")});
    CHECK(r.exit_code == 3);
    CHECK(r.err.find(b.names) != std::string::npos);
  }
  // A file name past the system's limit, in a center's levels (was a filesystem exception, exit 1).
  std::string levels;
  for (const char* l : {"feature_based", "low", "medium", "high"})
    levels += std::string(levels.empty() ? "" : ", ") + "\"" + l + "\": {\"file\": \"" + huge + ".ply\"}";
  write_file(t.path("other/manifest.json"), R"({"schema": "dermis.center/1", "members": ["a"], "levels": {)" + levels + "}}");
  r = run_dermis({"report", t.path("other")});
  CHECK(r.exit_code == 3);
  CHECK(r.err.find("manifest.json") != std::string::npos);
  CHECK(!exists(t.path("other/report.html")));
  // --images creates its folder with its parents (it is written into, not replaced).
  r = run_dermis({"report", t.path("meshes"), "-o", t.path("m.html"), "--images", t.path("pictures/of/meshes")});
  CHECK(r.exit_code == 0);
  CHECK(exists(t.path("pictures/of/meshes")));
}

TEST_CASE("report: a hierarchy folder becomes one HTML page that headless Chromium loads with every image", "[render][report]") {
  TempDir t;
  build_hierarchy(face_hierarchy(shared_scan("ict_face_identity003"), shared_landmarks("ict_face_identity003"), t.path("h")));
  const RunResult r = run_dermis({"report", t.path("h"), "--json"});
  REQUIRE(r.exit_code == 0);
  const std::string html_path = t.path("h") + "/report.html";
  const std::string html = read_file(html_path);
  std::size_t images = 0;
  for (std::size_t at = html.find("data:image/png;base64,"); at != std::string::npos; at = html.find("data:image/png;base64,", at + 1)) ++images;
  CHECK(images == 4);  // the levels, and each of the three skins' rebuilds
  CHECK(html.find("D_O-H") != std::string::npos);
  CHECK(html.find("http") == std::string::npos);  // nothing to fetch
  // The levels table: folds and creases beside the generic model's (the manifest's figures).
  CHECK(html.find("<th>folds (generic)</th>") != std::string::npos);
  const nlohmann::json m = nlohmann::json::parse(read_file(t.path("h") + "/manifest.json"));
  const nlohmann::json& high = m["distances"]["high"];
  CHECK(html.find("<td>" + high["folds"].dump() + " (" + high["generic_folds_subdivided"].dump() + ")</td>") != std::string::npos);
  CHECK(html.find("<td>" + high["creases_60"].dump() + " (" + high["generic_creases_60_subdivided"].dump() + ")</td>") != std::string::npos);

  const char* chromium = "/usr/bin/chromium";
  REQUIRE(exists(chromium));  // installed by scripts/setup.sh
  const std::string flags = " --headless --no-sandbox --disable-gpu --hide-scrollbars --user-data-dir=" + t.path("profile") +
                            " --virtual-time-budget=20000 ";
  const std::string dom = t.path("dom.html"), shot = t.path("shot.png");
  const std::string url = "file://" + html_path;
  REQUIRE(std::system((std::string(chromium) + flags + "--dump-dom '" + url + "' > '" + dom + "' 2>/dev/null").c_str()) == 0);
  const std::string loaded = read_file(dom);
  CHECK(loaded.find("data-images=\"4/4\"") != std::string::npos);
  CHECK(loaded.find("data-errors=\"0\"") != std::string::npos);
  REQUIRE(std::system((std::string(chromium) + flags + "--window-size=1400,2400 --screenshot='" + shot + "' '" + url +
                       "' > /dev/null 2>&1").c_str()) == 0);
  const Image screenshot = read_png(shot);
  CHECK(screenshot.width == 1400);
  CHECK(screenshot.height == 2400);
}
