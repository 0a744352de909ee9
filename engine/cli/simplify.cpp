// dermis simplify: a control model from a scan (engine/mesh/simplify.hpp).
#include "engine/cli/verbs.hpp"
#include "engine/mesh/simplify.hpp"
#include "engine/timing.hpp"
#include <iostream>

#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

Run attach_simplify(CLI::App* app, Common& common) {
  struct Options {
    std::string in, out;
    std::size_t triangles = 0;
    double fraction = 0, border = 1.0;
  };
  auto o = std::make_shared<Options>();
  app->add_option("input", o->in, "Scan (.ply .obj .stl .drc)")->required();
  CLI::Option* triangles = app->add_option("--triangles", o->triangles, "Target triangle count, border extension included (at or above the input's: the input is copied)")->check(CLI::Range(std::size_t(1), std::size_t(1) << 40));
  app->add_option("--fraction", o->fraction, "Target as a fraction of the input's triangles (e.g. 0.02)")->check(finite_in(1e-9, 1.0))->excludes(triangles);
  app->add_option("--border-extension", o->border, "Extend the control's open borders by this many boundary-edge lengths (0: off; thesis 4.3.1)")->check(CLI::Range(0.0, 10.0))->capture_default_str();
  app->add_option("-o,--output", o->out, "Output mesh (.ply .obj .stl .drc, by its extension)")->required();
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    check_mesh_verb_output(o->out, {o->in});
    TriangleMesh m = read_valid_mesh(o->in);
    const double t_read = since(t0);
    std::size_t target = o->triangles;
    if (!target && o->fraction > 0) target = static_cast<std::size_t>(o->fraction * double(m.triangle_count()));
    if (!o->triangles && !(o->fraction > 0)) throw SettingsError("simplify", "give --triangles or --fraction");
    if (!target)
      throw SettingsError("--fraction", format_number("%g", o->fraction) + " of " + std::to_string(m.triangle_count()) +
                                            " triangles is less than one triangle");
    const auto t1 = Clock::now();
    SimplifyReport r;
    SimplifySettings ss;
    ss.target_triangles = target;
    ss.border_width = o->border;
    const TriangleMesh out = simplify_mesh(m, ss, &r);
    const double t_simplify = since(t1);
    write_mesh(o->out, out, "dermis simplify");
    json j = {{"schema", "dermis.simplify/1"}, {"input", o->in}, {"output", o->out},
              {"subject_vertices", m.vertex_count()}, {"subject_triangles", m.triangle_count()},
              {"target_triangles", target}, {"output_vertices", r.output_vertices}, {"output_triangles", r.output_triangles},
              {"relative_error", r.relative_error}, {"sloppy_fallback", r.sloppy}, {"copied", r.copied},
              {"boundary_edges", r.boundary_edges}, {"border_extension", o->border}, {"border_triangles", r.border_triangles},
              {"seconds", {{"read", t_read}, {"simplify", t_simplify}, {"total", since(t0)}}}, {"threads", thread_count()}};
    if (r.copied)
      std::cerr << "dermis: note: the target (" << target << " triangles) is not below the input's " << m.triangle_count()
                << ": the input is copied" << (r.border_triangles ? ", with its border extended" : "") << "\n";
    emit(common, j, "simplified " + std::to_string(m.triangle_count()) + " -> " + std::to_string(r.output_triangles) + " triangles (" +
                        (r.border_triangles ? std::to_string(r.output_triangles - r.border_triangles) + " of the surface and " +
                                                  std::to_string(r.border_triangles) + " of the border's extension, "
                                            : std::string()) +
                        std::to_string(r.output_vertices) + " vertices), error " + format_number("%.3g", r.relative_error) + " of the extent" +
                        (r.sloppy ? " (sloppy fallback)" : "") + "\n");
    return 0;
  };
}

}  // namespace dermis::cli
