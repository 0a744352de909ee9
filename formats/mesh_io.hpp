// Reading and writing meshes by file type.
#pragma once

#include <string>

#include "kernels/loop_subdivision.hpp"

namespace dermis {

enum class MeshFormat { kPly, kObj, kStl, kDrc, kUnknown };

// By extension (case-insensitive), else by the file's first bytes.
MeshFormat detect_mesh_format(const std::string& path);

// Reads a whole mesh (PLY, OBJ, STL or Draco). Throws InputError.
TriangleMesh read_mesh(const std::string& path);

// Writes by extension: .ply (binary little-endian), .obj, .drc. Throws WriteError.
void write_mesh(const std::string& path, const TriangleMesh& mesh, const std::string& comment = "");

}  // namespace dermis
