// Feature points: a scan's landmarks and a generic model's feature definitions (thesis 3.2.1).
//
// Landmarks: `name,x,y,z` rows (a header row naming the columns is allowed), or MeshLab's
// picked-points XML (`.pp`: <point x=".." y=".." z=".." name=".." active="1"/>; inactive points
// are skipped). Features: `name,vertex,kind` rows, vertex a 0-based index into the generic mesh,
// kind `major` or `minor`. Errors name the file, the line and the reason: non-finite or
// malformed values, duplicate names, vertices out of range, an empty file.
#pragma once

#include <string>
#include <vector>

#include "formats/byte_source.hpp"
#include "kernels/types.hpp"

namespace dermis {

struct Landmark {
  std::string name;
  Vec3 position;
};

struct FeaturePoint {
  std::string name;
  VertexIndex vertex = 0;
  bool major = false;
};

std::vector<Landmark> read_landmarks(const std::string& path);
std::vector<FeaturePoint> read_features(const std::string& path, std::size_t vertex_count);
// The same on any byte source (its name stands for the path in errors and picks `.pp`).
std::vector<Landmark> read_landmarks(ByteSource source);
std::vector<FeaturePoint> read_features(ByteSource source, std::size_t vertex_count);
void write_landmarks(const std::string& path, const std::vector<Landmark>& points);

}  // namespace dermis
