// dermis subdivide: Loop subdivision of a mesh (kernels/loop_subdivision.hpp).
#include "engine/cli/verbs.hpp"
#include "engine/parallel.hpp"
#include "engine/timing.hpp"
#include "formats/mesh_io.hpp"

namespace dermis::cli {

Run attach_subdivide(CLI::App* app, Common& common) {
  struct Options {
    std::string in, out;
    int levels = 1;
  };
  auto o = std::make_shared<Options>();
  app->add_option("input", o->in, "Mesh")->required();
  app->add_option("--levels", o->levels, "Subdivision levels")->check(CLI::Range(0, 8));
  app->add_option("-o,--output", o->out, "Output mesh")->required();
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    check_mesh_verb_output(o->out, {o->in});
    TriangleMesh m = read_valid_mesh(o->in);
    const TriangleMesh out = loop_subdivide(m, o->levels, tbb_for);
    write_mesh(o->out, out, "dermis subdivide --levels " + std::to_string(o->levels));
    json j = {{"schema", "dermis.subdivide/1"}, {"input", o->in}, {"output", o->out}, {"subject_vertices", m.vertex_count()}, {"subject_triangles", m.triangle_count()},
              {"levels", o->levels}, {"output_vertices", out.vertex_count()}, {"output_triangles", out.triangle_count()},
              {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
    emit(common, j, "Loop x" + std::to_string(o->levels) + ": " + std::to_string(m.triangle_count()) + " -> " +
                        std::to_string(out.triangle_count()) + " triangles\n");
    return 0;
  };
}

}  // namespace dermis::cli
