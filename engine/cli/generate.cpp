// dermis generate: a procedural scan-like surface (engine/mesh/generate.hpp).
#include "engine/cli/verbs.hpp"
#include "engine/mesh/generate.hpp"
#include "engine/timing.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"

namespace dermis::cli {

Run attach_generate(CLI::App* app, Common& common) {
  struct Options {
    std::string out;
    std::size_t triangles = 500000;
    std::uint32_t seed = 1;
  };
  auto o = std::make_shared<Options>();
  app->add_option("--triangles", o->triangles, "Approximate triangle count (at least 2)")->capture_default_str()->check(CLI::Range(std::size_t(2), std::size_t(1) << 40));
  app->add_option("--seed", o->seed, "Noise seed")->capture_default_str();
  app->add_option("-o,--output", o->out, "Output mesh")->required();
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    check_mesh_verb_output(o->out, {});
    const ScanLikeGrid g = scan_like_grid(o->triangles, o->seed);
    if (g.vertices() >= kNoTriangle) throw SettingsError("--triangles", std::to_string(o->triangles) + " needs more than 2^32 - 1 vertices");
    const char* comment = "dermis generate (procedural scan-like surface, derived data)";
    bool streamed = false;
    if (detect_mesh_format(o->out) == MeshFormat::kPly) {
      write_scan_like_ply(o->out, g, comment);  // streamed: one band of rows in memory
      streamed = true;
    } else {
      write_mesh(o->out, generate_scan_like(o->triangles, o->seed), comment);
    }
    json j = {{"schema", "dermis.generate/1"}, {"output", o->out}, {"output_vertices", g.vertices()},
              {"output_triangles", g.triangles()}, {"streamed", streamed}, {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
    emit(common, j, "wrote " + o->out + ": " + std::to_string(g.vertices()) + " vertices, " + std::to_string(g.triangles()) + " triangles\n");
    return 0;
  };
}

}  // namespace dermis::cli
