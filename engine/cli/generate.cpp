// dermis generate: a procedural scan-like surface (engine/mesh/generate.hpp).
#include "engine/cli/verbs.hpp"
#include "engine/mesh/generate.hpp"
#include "engine/timing.hpp"
#include "formats/mesh_io.hpp"

namespace dermis::cli {

Run attach_generate(CLI::App* app, Common& common) {
  struct Options {
    std::string out;
    std::size_t triangles = 500000;
    std::uint32_t seed = 1;
  };
  auto o = std::make_shared<Options>();
  app->add_option("--triangles", o->triangles, "Approximate triangle count")->capture_default_str();
  app->add_option("--seed", o->seed, "Noise seed")->capture_default_str();
  app->add_option("-o,--output", o->out, "Output mesh")->required();
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    check_mesh_verb_output(o->out, {});
    const TriangleMesh m = generate_scan_like(o->triangles, o->seed);
    write_mesh(o->out, m, "dermis generate (procedural scan-like surface, derived data)");
    json j = {{"schema", "dermis.generate/1"}, {"output", o->out}, {"output_vertices", m.vertex_count()},
              {"output_triangles", m.triangle_count()}, {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
    emit(common, j, "wrote " + o->out + ": " + std::to_string(m.vertex_count()) + " vertices, " + std::to_string(m.triangle_count()) + " triangles\n");
    return 0;
  };
}

}  // namespace dermis::cli
