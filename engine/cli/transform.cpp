// dermis transform: a mesh scaled, rotated and moved (kernels/transform.hpp): an edited control.
#include "engine/cli/verbs.hpp"
#include "engine/timing.hpp"
#include "formats/mesh_io.hpp"
#include "kernels/transform.hpp"

namespace dermis::cli {

Run attach_transform(CLI::App* app, Common& common) {
  struct Options {
    std::string in, out;
    double scale = 1.0;
    std::vector<double> translate, rotate;
  };
  auto o = std::make_shared<Options>();
  app->add_option("input", o->in, "Mesh")->required();
  app->add_option("--scale", o->scale, "Uniform scale about the origin")->capture_default_str();
  app->add_option("--rotate", o->rotate, "Rotation in degrees about x, then y, then z")->expected(3);
  app->add_option("--translate", o->translate, "Translation x y z")->expected(3);
  app->add_option("-o,--output", o->out, "Output mesh")->required();
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    check_mesh_verb_output(o->out, {o->in});
    TriangleMesh m = read_valid_mesh(o->in);
    Similarity t;
    t.scale = o->scale;
    if (!o->rotate.empty()) t.rotate_degrees = {o->rotate[0], o->rotate[1], o->rotate[2]};
    if (!o->translate.empty()) t.translate = {o->translate[0], o->translate[1], o->translate[2]};
    apply_similarity(t, m.xyz);
    write_mesh(o->out, m, "dermis transform");
    json j = {{"schema", "dermis.transform/1"}, {"input", o->in}, {"output", o->out}, {"subject_vertices", m.vertex_count()}, {"subject_triangles", m.triangle_count()},
              {"output_triangles", m.triangle_count()}, {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
    emit(common, j, "transformed " + std::to_string(m.vertex_count()) + " vertices\n");
    return 0;
  };
}

}  // namespace dermis::cli
