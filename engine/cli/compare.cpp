// dermis compare: Metro-style distances between two meshes, both ways (engine/spatial/compare.hpp).
#include "engine/cli/verbs.hpp"
#include "engine/spatial/compare.hpp"
#include "engine/timing.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

Run attach_compare(CLI::App* app, Common& common) {
  struct Options {
    std::string a, b;
  };
  auto o = std::make_shared<Options>();
  app->add_option("a", o->a, "Mesh A")->required();
  app->add_option("b", o->b, "Mesh B (reference: relative figures use its bbox diagonal)")->required();
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    if (o->a == "-" && o->b == "-") throw SettingsError("compare", "stdin ('-') can be only one of the two meshes");
    const TriangleMesh a = read_valid_mesh(o->a);
    const TriangleMesh b = read_valid_mesh(o->b);
    if (a.triangle_count() == 0) throw InputError(o->a, "", "mesh has no triangles");
    if (b.triangle_count() == 0) throw InputError(o->b, "", "mesh has no triangles");
    const CompareReport r = compare_meshes(a, b);
    const double diag = r.diagonal > 0 ? r.diagonal : 1;
    json j = {{"schema", "dermis.compare/1"}, {"a", o->a}, {"b", o->b},
              {"subject_vertices", r.a_vertices}, {"subject_triangles", r.a_triangles},
              {"reference_vertices", r.b_vertices}, {"reference_triangles", r.b_triangles},
              {"bbox_diagonal", r.diagonal}, {"a_to_b", stats_json(r.a_to_b, diag)}, {"b_to_a", stats_json(r.b_to_a, diag)},
              {"hausdorff", r.hausdorff()}, {"hausdorff_rel", r.hausdorff() / diag},
              {"seconds", {{"total", since(t0)}, {"distances", r.seconds}}}, {"threads", thread_count()}};
    const auto f = [](const char* format, double v) { return format_number(format, v); };
    std::string human;
    for (const auto& [name, s] : {std::pair<const char*, const DistanceStats&>{"A -> B", r.a_to_b}, {"B -> A", r.b_to_a}})
      human += std::string(name) + ": min " + f("%.6g", s.min) + "  max " + f("%.6g", s.max) + "  mean " + f("%.6g", s.mean()) +
               "  rms " + f("%.6g", s.rms()) + "   (max " + f("%.3e", s.max / diag) + ", rms " + f("%.3e", s.rms() / diag) +
               " of the diagonal " + f("%.6g", r.diagonal) + ")\n";
    human += "Hausdorff: " + f("%.6g", r.hausdorff()) + " (" + f("%.3e", r.hausdorff() / diag) + " of the diagonal)\n";
    emit(common, j, human);
    return 0;
  };
}

}  // namespace dermis::cli
