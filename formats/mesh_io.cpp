// Mesh reading and writing by file type, and the mesh validation.
#include "formats/mesh_io.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <unistd.h>

#include "formats/drc.hpp"
#include "formats/error.hpp"
#include "formats/interrupt.hpp"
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

bool is_stream_path(const std::string& path) {
  if (path == "-") return true;
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode) && !S_ISDIR(st.st_mode);
}

StreamInput::StreamInput(const std::string& path) : name_(path == "-" ? std::string("<stdin>") : path) {
  if (path == "-") {
    fd_ = 0;
    return;
  }
  // Non-blocking open: a FIFO's open would otherwise wait for its writer, deaf to an interrupt;
  // the reads then block again (after a poll), as a pipe's do.
  fd_ = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) throw InputError(path, "", std::string("cannot open: ") + std::strerror(errno));
  own_ = true;
  const int flags = ::fcntl(fd_, F_GETFL);
  if (flags >= 0) ::fcntl(fd_, F_SETFL, flags & ~O_NONBLOCK);
}

StreamInput::~StreamInput() {
  if (own_) ::close(fd_);
}

std::size_t StreamInput::read_some(char* buf, std::size_t n) {
  for (;;) {
    throw_if_interrupted();
    pollfd p{fd_, POLLIN, 0};
    const int ready = ::poll(&p, 1, 100);  // never restarted after a signal: EINTR, then the check
    if (ready < 0 && errno != EINTR) throw InputError(name_, at_byte(offset_), std::string("read error: ") + std::strerror(errno));
    if (ready <= 0) continue;
    const ssize_t got = ::read(fd_, buf, n);
    if (got < 0) {
      if (errno == EINTR || errno == EAGAIN) continue;
      throw InputError(name_, at_byte(offset_), std::string("read error: ") + std::strerror(errno));
    }
    offset_ += static_cast<std::uint64_t>(got);
    return static_cast<std::size_t>(got);
  }
}

std::string read_stream(const std::string& path) {
  StreamInput in(path);
  std::string bytes;
  char buf[1 << 16];
  while (const std::size_t n = in.read_some(buf, sizeof buf)) bytes.append(buf, n);
  throw_if_interrupted();  // an interrupt that came with the end is still an interrupt
  return bytes;
}

TriangleMesh read_mesh_bytes(const std::string& name, std::string_view bytes) {
  const std::string e = extension(name);
  const auto starts = [&](const char* m) { return bytes.substr(0, std::strlen(m)) == m; };
  if (e == "ply" || (e != "obj" && e != "stl" && e != "drc" && starts("ply"))) return read_ply(ByteSource::from_bytes(name, bytes));
  if (e == "drc" || (e.empty() && starts("DRACO"))) return read_drc_bytes(name, bytes);
  if (e == "stl" || (e.empty() && starts("solid"))) return read_stl(ByteSource::from_bytes(name, bytes));
  if (e == "obj" || (e.empty() && (starts("v ") || starts("#") || starts("o ") || starts("mtllib")))) return read_obj(ByteSource::from_bytes(name, bytes));
  if (bytes.empty()) throw InputError(name, at_byte(0), "empty input");
  throw InputError(name, "", "unknown mesh format (expected PLY, OBJ, STL or Draco bytes)");
}

TriangleMesh read_mesh(const std::string& path) {
  if (is_stream_path(path)) return read_mesh_bytes(path == "-" ? std::string("<stdin>") : path, read_stream(path));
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

TriangleMesh read_valid_mesh(const std::string& path) {
  TriangleMesh m = read_mesh(path);
  validate_mesh(m, path);
  return m;
}

void check_mesh_output(const std::string& path) {
  if (path.empty()) throw SettingsError("-o", "an empty name: a mesh is written as a file named *.ply, *.obj, *.stl or *.drc");
  if (path == "-") throw SettingsError("-o", "-: a mesh is written to a file named *.ply, *.obj, *.stl or *.drc, not to stdout");
  const std::string e = extension(path);
  std::error_code ec;
  if (e != "ply" && e != "obj" && e != "stl" && e != "drc")
    throw SettingsError("-o", path + ": a mesh is written as .ply, .obj, .stl or .drc" +
                                  (std::filesystem::is_directory(path, ec) ? std::string(" (that name is a folder)")
                                   : e.empty()                             ? std::string(" (the name has no extension)")
                                                                           : ", not ." + e));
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
