// Reading and writing meshes by file type.
#pragma once

#include <string>
#include <string_view>

#include "kernels/loop_subdivision.hpp"

namespace dermis {

enum class MeshFormat { kPly, kObj, kStl, kDrc, kUnknown };

// By extension (case-insensitive), else by the file's first bytes.
MeshFormat detect_mesh_format(const std::string& path);

// "-" (stdin) or a path that is neither a regular file nor a folder (a pipe, /dev/stdin).
bool is_stream_path(const std::string& path);
// The whole stream (stdin for "-"). Throws InputError.
std::string read_stream(const std::string& path);
// Reading stdin ("-") or a pipe/FIFO in pieces that an interrupt ends (within 0.1 s, even while
// no byte arrives): open, then read_some until it returns 0 (the end). Throws InputError, and
// Interrupted when the run is interrupted.
class StreamInput {
 public:
  explicit StreamInput(const std::string& path);
  ~StreamInput();
  StreamInput(const StreamInput&) = delete;
  StreamInput& operator=(const StreamInput&) = delete;
  std::size_t read_some(char* buf, std::size_t n);
  const std::string& name() const { return name_; }  // "<stdin>" for "-"

 private:
  std::string name_;
  int fd_ = -1;
  bool own_ = false;
  std::uint64_t offset_ = 0;
};
// A mesh from bytes in memory, by `name`'s extension, else by its first bytes.
TriangleMesh read_mesh_bytes(const std::string& name, std::string_view bytes);

// Reads a whole mesh (PLY, OBJ, STL or Draco); "-" reads stdin. Throws InputError.
TriangleMesh read_mesh(const std::string& path);

// Checks indices against the vertex count and coordinates for finiteness (a reader's job,
// repeated for meshes built in memory); throws InputError naming `name`.
void validate_mesh(const TriangleMesh& m, const std::string& name);

// read_mesh, then validate_mesh: a mesh ready for the engine. Throws InputError.
TriangleMesh read_valid_mesh(const std::string& path);

// Refuses (SettingsError, exit 2) an output name whose extension is not a mesh format.
void check_mesh_output(const std::string& path);

// Writes by extension, each keeping every vertex and triangle in order: .ply (binary
// little-endian), .obj, .stl (binary; vertices renumbered by first use on reading), .drc
// (sequential, lossless). Any other extension: SettingsError. Throws WriteError.
void write_mesh(const std::string& path, const TriangleMesh& mesh, const std::string& comment = "");

}  // namespace dermis
