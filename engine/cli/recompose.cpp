// dermis recompose: a preliminary model plus a skin detail (engine/face/detail.hpp).
#include "engine/cli/verbs.hpp"
#include "engine/face/detail.hpp"
#include "engine/skin/control.hpp"
#include "engine/timing.hpp"
#include "formats/mesh_io.hpp"

namespace dermis::cli {

Run attach_recompose(CLI::App* app, Common& common) {
  struct Options {
    std::string preliminary, detail, out;
  };
  auto o = std::make_shared<Options>();
  app->add_option("preliminary", o->preliminary, "Preliminary model")->required();
  app->add_option("detail", o->detail, "A .detail computed on the same structure")->required();
  app->add_option("-o,--output", o->out, "Output model (.ply .obj .stl .drc, by its extension)")->required();
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    check_mesh_verb_output(o->out, {o->preliminary, o->detail});
    const TriangleMesh p = read_valid_mesh(o->preliminary);
    const TriangleMesh r = recompose(p, fingerprint_of(p), read_detail(o->detail), o->detail);
    write_mesh(o->out, r, "dermis recompose");
    json j = {{"schema", "dermis.recompose/1"}, {"output", o->out}, {"subject_vertices", p.vertex_count()},
              {"subject_triangles", p.triangle_count()}, {"output_triangles", r.triangle_count()},
              {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
    emit(common, j, "recomposed " + std::to_string(r.vertex_count()) + " vertices\n");
    return 0;
  };
}

}  // namespace dermis::cli
