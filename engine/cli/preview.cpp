// dermis preview: meshes rendered headless to PNG, optionally as heat maps of their distance to a
// reference (engine/pictures/preview.hpp).
#include "engine/cli/verbs.hpp"
#include "engine/pictures/preview.hpp"
#include "engine/timing.hpp"

namespace dermis::cli {

namespace {

json metro_json(const PreviewMetro& m) {
  return {{"mesh", m.mesh}, {"to_reference", {{"mean", m.to_reference.mean()}, {"rms", m.to_reference.rms()}, {"max", m.to_reference.max}}},
          {"from_reference", {{"mean", m.from_reference.mean()}, {"rms", m.from_reference.rms()}, {"max", m.from_reference.max}}},
          {"hausdorff", m.hausdorff}, {"reference_diagonal", m.reference_diagonal}};
}

}  // namespace

Run attach_preview(CLI::App* app, Common& common) {
  struct Options {
    PreviewSettings s;
    std::vector<std::string> views;
    std::string size = "1200x800", range = "auto";
    std::vector<double> camera, up, forward;
  };
  auto o = std::make_shared<Options>();
  PreviewSettings& cfg = o->s;
  app->add_option("meshes", cfg.meshes, "Mesh(es), drawn side by side")->required();
  app->add_option("-o,--output", cfg.output_path, "Output .png")->required();
  app->add_option("--view", o->views, "front, side, iso, or AZ,EL in degrees; repeat for several rows (default front)");
  app->add_option("--size", o->size, "Image size WxH, 1..16384 per side")->capture_default_str();
  app->add_option("--against", cfg.against, "Reference mesh: colour each mesh by its distance to it (exact point queries, full resolution)");
  app->add_option("--range", o->range, "Heat-map maximum: auto (the --percentile of the distances, at least 1e-9 of the reference's diagonal, so that float-level differences stay dark), an absolute distance, or N% of the reference's diagonal")->capture_default_str();
  app->add_option("--percentile", cfg.percentile, "Percentile of the distances for --range auto")->check(CLI::Range(0.5, 1.0))->capture_default_str();
  app->add_flag("--compare", cfg.compare, "With --against: panels reference | mesh | error");
  app->add_option("--landmarks", cfg.landmarks_path, "Feature points (name,x,y,z CSV or MeshLab .pp) drawn as discs on every panel (a ring where the surface hides one)");
  app->add_flag("!--own-frames,--same-frame", cfg.same_frame, "--same-frame (default): the panels share one frame, so sizes compare; --own-frames: each panel is framed on its own mesh's box");
  app->add_option("--camera", o->camera, "Eye position X Y Z (aimed at the bounding-box center; must lie outside the mesh's bounding box)")->expected(3);
  app->add_option("--up", o->up, "Up axis of the model (default 0 1 0)")->expected(3);
  app->add_option("--forward", o->forward, "Where the model looks (default 0 0 1)")->expected(3);
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    PreviewSettings& s = o->s;
    require_extension(s.output_path, ".png", "a picture");
    check_output(s.output_path, {});
    parse_image_size(o->size, &s.width, &s.height);
    if (o->views.empty()) o->views = {"front"};
    for (const std::string& v : o->views) s.views.push_back(parse_view(v));
    if (!o->up.empty()) s.camera.up = {o->up[0], o->up[1], o->up[2]};
    if (!o->forward.empty()) s.camera.forward = {o->forward[0], o->forward[1], o->forward[2]};
    if (!o->camera.empty()) s.camera.eye = Vec3{o->camera[0], o->camera[1], o->camera[2]};
    if (!s.against.empty()) s.range = parse_heat_range(o->range);
    const PreviewReport r = preview(s);
    json drawn = json::array();
    for (const auto& m : r.meshes) drawn.push_back({{"file", m.path}, {"vertices", m.vertices}, {"triangles", m.triangles}});
    json metro = json::array();
    for (const PreviewMetro& m : r.metro) metro.push_back(metro_json(m));
    json j = {{"schema", "dermis.preview/1"}, {"output", s.output_path}, {"width", r.width}, {"height", r.height},
              {"panels", r.panels}, {"views", o->views}, {"meshes", drawn},
              {"subject_vertices", r.first_vertices}, {"subject_triangles", r.first_triangles},
              {"range", r.range}, {"landmarks", r.landmarks}, {"same_frame", s.same_frame}, {"metro", metro}, {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
    std::string human = "wrote " + s.output_path + " (" + std::to_string(r.width) + "x" + std::to_string(r.height) + ")\n";
    for (const std::string& l : r.footer) human += "  " + l + "\n";
    emit(common, j, human);
    return 0;
  };
}

}  // namespace dermis::cli
