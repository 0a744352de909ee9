// dermis detail: the skin detail between a refined model and its preliminary model
// (engine/face/detail.hpp).
#include "engine/cli/verbs.hpp"
#include "engine/face/detail.hpp"
#include "engine/skin/control.hpp"
#include "engine/timing.hpp"
#include "formats/mesh_io.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

Run attach_detail(CLI::App* app, Common& common) {
  struct Options {
    std::string refined, preliminary, out;
  };
  auto o = std::make_shared<Options>();
  app->add_option("refined", o->refined, "Refined model")->required();
  app->add_option("preliminary", o->preliminary, "Preliminary model of the same structure")->required();
  app->add_option("-o,--output", o->out, "Output .detail")->required();
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    require_extension(o->out, ".detail", "a skin detail");
    check_output(o->out, {o->refined, o->preliminary});
    const TriangleMesh r = read_valid_mesh(o->refined), p = read_valid_mesh(o->preliminary);
    const Detail d = compute_detail(r, p, fingerprint_of(p), o->refined);
    write_detail(o->out, d);
    const double largest = largest_offset(d);
    json j = {{"schema", "dermis.detail/1"}, {"output", o->out}, {"subject_vertices", r.vertex_count()},
              {"subject_triangles", r.triangle_count()}, {"largest_offset", largest}, {"seconds", {{"total", since(t0)}}},
              {"threads", thread_count()}};
    emit(common, j, "detail of " + std::to_string(r.vertex_count()) + " vertices, largest offset " + format_number("%.6g", largest) + "\n");
    return 0;
  };
}

}  // namespace dermis::cli
