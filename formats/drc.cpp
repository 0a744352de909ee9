// Draco.drc meshes through the draco library.
#include "formats/drc.hpp"

#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <fstream>
#include <iterator>

#include "formats/atomic_file.hpp"
#include "formats/error.hpp"

namespace dermis {

TriangleMesh read_drc(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "", "cannot open");
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return read_drc_bytes(path, bytes);
}

TriangleMesh read_drc_bytes(const std::string& path, std::string_view bytes) {
  if (bytes.empty()) throw InputError(path, at_byte(0), "empty file");
  draco::DecoderBuffer buffer;
  buffer.Init(bytes.data(), bytes.size());
  const auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
  if (!type.ok()) throw InputError(path, at_byte(0), "not a Draco file: " + type.status().error_msg_string());
  if (type.value() != draco::TRIANGULAR_MESH) throw InputError(path, at_byte(0), "Draco file holds a point cloud, not a triangle mesh");
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok()) throw InputError(path, "", "Draco decoder: " + decoded.status().error_msg_string());
  const std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
  const draco::PointAttribute* pos = mesh->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (!pos || pos->num_components() < 3) throw InputError(path, "", "Draco mesh has no 3-component POSITION attribute");
  TriangleMesh m;
  const std::uint32_t np = mesh->num_points();
  m.xyz.resize(3 * std::size_t(np));
  for (std::uint32_t i = 0; i < np; ++i) {
    float v[3];
    if (!pos->ConvertValue<float, 3>(pos->mapped_index(draco::PointIndex(i)), v))
      throw InputError(path, "", "cannot convert position of point " + std::to_string(i));
    for (int k = 0; k < 3; ++k) {
      if (!std::isfinite(v[k])) throw InputError(path, "", "point " + std::to_string(i) + " has a non-finite coordinate");
      m.xyz[3 * std::size_t(i) + k] = v[k];
    }
  }
  m.triangles.resize(3 * std::size_t(mesh->num_faces()));
  for (std::uint32_t f = 0; f < mesh->num_faces(); ++f) {
    const auto& face = mesh->face(draco::FaceIndex(f));
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = face[k].value();
      if (v >= np) throw InputError(path, "", "face " + std::to_string(f) + " refers to point " + std::to_string(v) + " of " + std::to_string(np));
      m.triangles[3 * std::size_t(f) + k] = v;
    }
  }
  return m;
}

void write_drc(const std::string& path, const TriangleMesh& mesh, int quantization_bits) {
  // A draco::Mesh built point for point and face for face (not through the triangle-soup
  // builder, which merges and renumbers points), encoded sequentially: the decoder gives back
  // the same points in the same order and the same faces with the same corners. Without
  // quantization the positions are the float32 bits.
  draco::Mesh dm;
  const std::size_t nv = mesh.vertex_count();
  dm.set_num_points(static_cast<std::uint32_t>(nv));
  draco::GeometryAttribute ga;
  ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
  const int att = dm.AddAttribute(ga, true, static_cast<std::uint32_t>(nv));
  if (att < 0) throw WriteError("cannot build a Draco mesh for " + path);
  draco::PointAttribute* pa = dm.attribute(att);
  for (std::size_t i = 0; i < nv; ++i)
    pa->SetAttributeValue(draco::AttributeValueIndex(static_cast<std::uint32_t>(i)), mesh.xyz.data() + 3 * i);
  dm.SetNumFaces(mesh.triangle_count());
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    draco::Mesh::Face f;
    for (int k = 0; k < 3; ++k) f[k] = draco::PointIndex(mesh.triangles[3 * t + k]);
    dm.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(t)), f);
  }
  draco::Encoder enc;
  enc.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
  if (quantization_bits > 0) enc.SetAttributeQuantization(draco::GeometryAttribute::POSITION, quantization_bits);
  enc.SetSpeedOptions(5, 5);
  draco::EncoderBuffer out;
  const draco::Status st = enc.EncodeMeshToBuffer(dm, &out);
  if (!st.ok()) throw WriteError("Draco encoder: " + st.error_msg_string());
  write_file_atomic(path, std::string(out.data(), out.size()));
}

}  // namespace dermis
