// The applications of chapter 5 on hierarchy folders (`dermis hierarchy`): 3D skin transfer
// (5.1, aging and rejuvenation, resolution augmentation), the center face and center detail
// (5.2.1, 5.3.1), shape exaggeration by vector scaling with the scan rebuilt from its 3D skin
// (5.2.2-5.2.4) and detail exaggeration by scalar scaling (5.3.2-5.3.3). Every level of every
// face shares one structure (the generic model's, subdivided); mixing structures is an
// InputError naming both fingerprints.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "engine/skin/reconstruct.hpp"
#include "formats/detail.hpp"
#include "kernels/loop_subdivision.hpp"

namespace dermis {

// The levels a hierarchy folder holds, in order; their files are OUT/<level>.ply.
inline const char* const kLevels[] = {"feature_based", "low", "medium", "high"};
// "low", "medium" or "high" (also "L", "M", "H"); SettingsError otherwise.
std::string parse_level(const std::string& s);
// A level model of a hierarchy folder (`dir`/<level>.ply); InputError naming it when missing.
TriangleMesh read_level(const std::string& dir, const std::string& level);

// 5.1: the 3D skin of one face rebuilt on another's level model: that face's shape with the
// donor's scan connectivity and skin detail (eq. 5.2). The level is the one the skin was captured
// on (D_O-L: low, D_O-M: medium, D_O-H: high). Throws InputError (structures that differ).
struct TransferSettings {
  std::string skin_path;   // the donor's D_O-?.skin
  std::string onto_dir;    // the recipient's hierarchy folder
  std::string output_path;
  std::string level;       // empty: from the skin's name
  ReconstructSettings::Unmapped unmapped = ReconstructSettings::Unmapped::kRemove;
};
struct TransferReport {
  std::string level, control_path;
  ReconstructReport rebuild;
};
TransferReport transfer_skin(const TransferSettings& s);

// 5.2.1 and 5.3.1: the center face of F hierarchies, level by level (eq. 5.3), and the center
// detail of each of their skin details, the per-vertex mean magnitude (eq. 5.12). OUT holds
// <level>.ply, center_<detail>.detail (the magnitude in x of each offset; y, z zero) and
// manifest.json (schema dermis.center/1).
struct CenterReport {
  std::size_t faces = 0;
  std::vector<std::string> levels, details;
  std::map<std::string, double> level_seconds;  // per level and per center detail: read, averaged, written
  std::map<std::string, std::uint64_t> vertices, triangles;  // per level of the center face
  // The largest high level's bounding-box diagonal over the smallest: far from 1, the faces are
  // not in one frame and scale (the thesis's faces are), and their center mixes sizes.
  double diagonal_spread = 1;
  double seconds = 0;
};
CenterReport center_faces(const std::vector<std::string>& dirs, const std::string& out_dir);

// 5.2.2: v_center + (1 + ef)(v_person - v_center) per vertex (eq. 5.4-5.6). Throws InputError
// when the structures differ.
TriangleMesh exaggerate_shape(const TriangleMesh& person, const TriangleMesh& center, double factor, const std::string& person_name,
                              const std::string& center_name);

// 5.2.3-5.2.4: the person's level exaggerated against the center's, then the scan rebuilt from
// the person's 3D skin on that level (eq. 5.9, 5.10). OUT holds <level>_exaggerated.ply,
// scan_exaggerated.ply (when the person's folder has the skin) and manifest.json.
struct ExaggerateSettings {
  std::string person_dir, center_dir, out_dir, level = "low";
  double factor = 0;
  ReconstructSettings::Unmapped unmapped = ReconstructSettings::Unmapped::kRemove;
};
struct ExaggerateReport {
  std::string level;
  bool rebuilt = false;
  std::uint64_t scan_vertices = 0, scan_triangles = 0;
  double max_move = 0;  // the largest vertex displacement of the level, absolute
  double seconds = 0;
  ReconstructReport rebuild;
};
ExaggerateReport exaggerate_and_rebuild(const ExaggerateSettings& s);

// 5.3.2: D + ef (|D| - D_center) U_D per vertex (eq. 5.13, 5.15), U_D = D / |D| (a zero offset
// stays zero). `center` holds the center magnitudes in x.
Detail exaggerate_detail(const Detail& person, const Detail& center, double factor, const std::string& person_name,
                         const std::string& center_name);

// 5.3.3: the person's detail ("H-L", "H-M" or "M-L") exaggerated against the center detail and
// recomposed on the person's lower level subdivided as the detail requires (eq. 5.14, 5.16: for
// H-L the low model subdivided four times). OUT holds <upper>_exaggerated.ply and manifest.json.
struct DetailExaggerateSettings {
  std::string person_dir, center_dir, out_dir, detail = "H-L";
  double factor = 0;
};
struct DetailExaggerateReport {
  std::string detail, base_level, output_level;
  int subdivisions = 0;
  std::uint64_t vertices = 0, triangles = 0;
  double seconds = 0;
};
DetailExaggerateReport exaggerate_detail_and_recompose(const DetailExaggerateSettings& s);

}  // namespace dermis
