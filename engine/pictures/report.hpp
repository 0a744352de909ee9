// `dermis report`: one self-contained HTML page for a folder (images embedded as PNG data URIs,
// no script or style from outside, so it opens in any browser with nothing else installed).
//
// A hierarchy folder (manifest.json of schema dermis.hierarchy/1): the feature-based, low, medium
// and high models side by side (front and three-quarter views); each 3D skin rebuilt on its level
// next to the scan, with the heat map of the rebuild's distance to the scan and its Metro
// numbers; tables of the levels, the refinement counts, the skins' coverage and the time of each
// step, all from the manifest. The folders of chapter 5 (manifests dermis.exaggerate/1,
// dermis.exaggerate-detail/1, dermis.center/1): before | after | the change as a heat map (the
// person's level and the exaggerated one, the scan and its rebuild on it; the person's model and
// the one with the exaggerated detail; the center's levels, then each member against the center),
// with the change's mean, RMS and max in % of the scan's diagonal. Any other folder: a preview of
// every mesh in it, with its counts.
// The page checks its own images when it loads and records the result on <body data-images>;
// script and resource errors are counted on <html data-errors>.
#pragma once

#include <string>
#include <vector>

namespace dermis {

struct ReportSummary {
  std::string kind;  // "hierarchy", "center", "exaggerate", "exaggerate-detail" or "meshes"
  int images = 0;
  std::vector<std::string> image_files;  // the PNGs written to images_dir, in page order
  double seconds = 0;
};

// Throws InputError when the folder has nothing to report or a file named in it is unreadable.
// With `images_dir`, each picture of the page is also written there as a PNG (NN_caption.png,
// the folder created), each file atomically, before the page.
ReportSummary write_report(const std::string& folder, const std::string& output_html, const std::string& images_dir = "");

}  // namespace dermis
