// A skin's scan through Draco's Edgebreaker and back (skin 2.1 MESH chunks; the chunk itself is
// framed and read in skin.cpp).
#include "formats/skin_mesh.hpp"

#include <draco/compression/decode.h>
#include <draco/compression/mesh/mesh_edgebreaker_encoder.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <array>
#include <cmath>

namespace dermis {

bool draco_round_trip(Span<const float> xyz, Span<const VertexIndex> triangles, double step, const float origin[3],
                      DracoRoundTrip* out) {
  const std::size_t nv = xyz.size() / 3, nt = triangles.size() / 3;
  if (nv == 0 || nt == 0 || !(step > 0)) return false;
  // The grid: 2^bits - 1 steps of `step` must span every coordinate from the origin.
  float hi = 0;
  for (std::size_t i = 0; i < nv; ++i)
    for (int k = 0; k < 3; ++k) hi = std::max(hi, xyz[3 * i + k] - origin[k]);
  int bits = 1;
  while (bits < 30 && step * (std::ldexp(1.0, bits) - 1) < double(hi)) ++bits;
  if (step * (std::ldexp(1.0, bits) - 1) < double(hi)) return false;
  const float range = static_cast<float>(step * (std::ldexp(1.0, bits) - 1));

  // Point for point and face for face: no point is merged, so each decoded point is one vertex.
  draco::Mesh mesh;
  mesh.set_num_points(static_cast<std::uint32_t>(nv));
  draco::GeometryAttribute ga;
  ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
  const int att = mesh.AddAttribute(ga, true, static_cast<std::uint32_t>(nv));
  if (att < 0) return false;
  draco::PointAttribute* pa = mesh.attribute(att);
  for (std::size_t i = 0; i < nv; ++i) pa->SetAttributeValue(draco::AttributeValueIndex(static_cast<std::uint32_t>(i)), xyz.data() + 3 * i);
  mesh.SetNumFaces(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    draco::Mesh::Face f;
    for (int k = 0; k < 3; ++k) f[k] = draco::PointIndex(triangles[3 * t + k]);
    mesh.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(t)), f);
  }
  draco::EncoderOptions options = draco::EncoderOptions::CreateDefaultOptions();
  options.SetSpeed(0, 0);
  options.SetGlobalInt("encoding_method", draco::MESH_EDGEBREAKER_ENCODING);
  options.SetAttributeInt(att, "quantization_bits", bits);
  options.SetAttributeVector(att, "quantization_origin", 3, origin);
  options.SetAttributeFloat(att, "quantization_range", range);
  draco::MeshEdgebreakerEncoder encoder;
  encoder.SetMesh(mesh);
  draco::EncoderBuffer buffer;
  if (!encoder.Encode(options, &buffer).ok()) return false;
  const draco::MeshAttributeIndicesEncodingData* order = encoder.GetAttributeEncodingData(att);
  if (!order) return false;

  draco::DecoderBuffer in;
  in.Init(buffer.data(), buffer.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&in);
  if (!decoded.ok()) return false;
  const std::unique_ptr<draco::Mesh> back = std::move(decoded).value();
  const draco::PointAttribute* pos = back->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (!pos || back->num_faces() != nt) return false;
  const std::uint32_t np = back->num_points();
  out->input_of_point.resize(np);
  out->xyz.resize(3 * std::size_t(np));
  std::vector<char> seen(nv, 0);
  const auto& corners = order->encoded_attribute_value_index_to_corner_map;
  for (std::uint32_t p = 0; p < np; ++p) {
    const std::uint32_t value = pos->mapped_index(draco::PointIndex(p)).value();
    if (value >= corners.size()) return false;
    const std::uint32_t c = corners[value].value();
    if (c / 3 >= nt) return false;
    const std::uint32_t v = mesh.face(draco::FaceIndex(c / 3))[c % 3].value();
    out->input_of_point[p] = v;
    seen[v] = 1;
    if (!pos->ConvertValue<float, 3>(pos->mapped_index(draco::PointIndex(p)), out->xyz.data() + 3 * std::size_t(p))) return false;
  }
  if (std::find(seen.begin(), seen.end(), 0) != seen.end()) return false;  // a vertex Draco left out
  // Every triangle back with its corners in cyclic order: the two lists sorted, each triangle
  // starting at its lowest vertex, must be equal.
  out->faces.resize(3 * nt);
  std::vector<std::array<VertexIndex, 3>> a(nt), b(nt);
  const auto canonical = [](VertexIndex x, VertexIndex y, VertexIndex z) {
    if (y < x && y <= z) return std::array<VertexIndex, 3>{y, z, x};
    if (z < x && z < y) return std::array<VertexIndex, 3>{z, x, y};
    return std::array<VertexIndex, 3>{x, y, z};
  };
  for (std::size_t t = 0; t < nt; ++t) {
    const auto& f = back->face(draco::FaceIndex(static_cast<std::uint32_t>(t)));
    for (int k = 0; k < 3; ++k) {
      if (f[k].value() >= np) return false;
      out->faces[3 * t + k] = f[k].value();
    }
    b[t] = canonical(out->input_of_point[f[0].value()], out->input_of_point[f[1].value()], out->input_of_point[f[2].value()]);
    a[t] = canonical(triangles[3 * t], triangles[3 * t + 1], triangles[3 * t + 2]);
  }
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  if (a != b) return false;
  out->bytes.assign(buffer.data(), buffer.data() + buffer.size());
  return true;
}

}  // namespace dermis
