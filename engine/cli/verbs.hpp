// The verbs of the program, one file each (engine/cli/<verb>.cpp); main.cpp lists them in its
// table. Each adds its options and returns what runs it (engine/cli/verb.hpp).
#pragma once

#include <memory>

#include "engine/cli/verb.hpp"

namespace dermis::cli {

Run attach_simplify(CLI::App* app, Common& common);
Run attach_subdivide(CLI::App* app, Common& common);
Run attach_parameterize(CLI::App* app, Common& common);
Run attach_reconstruct(CLI::App* app, Common& common);
Run attach_compare(CLI::App* app, Common& common);
Run attach_info(CLI::App* app, Common& common);
Run attach_fit(CLI::App* app, Common& common);
Run attach_refine(CLI::App* app, Common& common);
Run attach_preview(CLI::App* app, Common& common);
Run attach_report(CLI::App* app, Common& common);
Run attach_landmarks(CLI::App* app, Common& common);
Run attach_hierarchy(CLI::App* app, Common& common);
Run attach_detail(CLI::App* app, Common& common);
Run attach_recompose(CLI::App* app, Common& common);
Run attach_transform(CLI::App* app, Common& common);
Run attach_generate(CLI::App* app, Common& common);

}  // namespace dermis::cli
