// Mesh reading and writing by file type, and the mesh validation.
#include "formats/mesh_io.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>

#include "formats/drc.hpp"
#include "formats/error.hpp"
#include "formats/obj.hpp"
#include "formats/ply.hpp"
#include "formats/stl.hpp"

namespace dermis {

namespace {
std::string extension(const std::string& path) {
  const std::size_t dot = path.find_last_of('.');
  const std::size_t slash = path.find_last_of('/');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string e = path.substr(dot + 1);
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}
}  // namespace

MeshFormat detect_mesh_format(const std::string& path) {
  const std::string e = extension(path);
  if (e == "ply") return MeshFormat::kPly;
  if (e == "obj") return MeshFormat::kObj;
  if (e == "stl") return MeshFormat::kStl;
  if (e == "drc") return MeshFormat::kDrc;
  std::ifstream in(path, std::ios::binary);
  char head[8] = {};
  in.read(head, sizeof head);
  if (std::memcmp(head, "ply", 3) == 0) return MeshFormat::kPly;
  if (std::memcmp(head, "DRACO", 5) == 0) return MeshFormat::kDrc;
  if (std::memcmp(head, "solid", 5) == 0) return MeshFormat::kStl;
  return MeshFormat::kUnknown;
}

TriangleMesh read_mesh(const std::string& path) {
  switch (detect_mesh_format(path)) {
    case MeshFormat::kPly: return read_ply(ByteSource::open_file(path));
    case MeshFormat::kObj: return read_obj(ByteSource::open_file(path));
    case MeshFormat::kStl: return read_stl(ByteSource::open_file(path));
    case MeshFormat::kDrc: return read_drc(path);
    case MeshFormat::kUnknown: break;
  }
  ByteSource::open_file(path);  // a missing file is reported as such
  throw InputError(path, "", "unknown mesh format (expected .ply, .obj, .stl or .drc)");
}

void check_mesh_output(const std::string& path) {
  const std::string e = extension(path);
  if (e != "ply" && e != "obj" && e != "stl" && e != "drc")
    throw SettingsError("-o", path + ": a mesh is written as .ply, .obj, .stl or .drc" +
                                  (e.empty() ? std::string(" (the name has no extension)") : ", not ." + e));
}

void write_mesh(const std::string& path, const TriangleMesh& mesh, const std::string& comment) {
  check_mesh_output(path);
  const std::string e = extension(path);
  if (e == "obj") return write_obj(path, mesh);
  if (e == "stl") return write_stl(path, mesh);
  if (e == "drc") return write_drc(path, mesh);
  write_ply(path, mesh, false, comment);
}

void validate_mesh(const TriangleMesh& m, const std::string& name) {
  const std::size_t nv = m.vertex_count();
  for (std::size_t i = 0; i < m.triangles.size(); ++i)
    if (m.triangles[i] >= nv)
      throw InputError(name, "", "triangle " + std::to_string(i / 3) + " refers to vertex " + std::to_string(m.triangles[i]) +
                                     " of " + std::to_string(nv));
  for (float x : m.xyz)
    if (!std::isfinite(x)) throw InputError(name, "", "non-finite vertex coordinate");
}

}  // namespace dermis
