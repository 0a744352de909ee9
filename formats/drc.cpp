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

namespace {

// Draco sizes its decoder's arrays from counts in the stream before it reads what they count (a
// 73-byte file found by fuzz_drc made it reserve 2.1 GB). The counts are read here first, along
// Draco's own layout (header, metadata, the connectivity's opening fields), and a count above 64
// per byte of the file is refused: no real mesh codes a face or a vertex in less than an eighth
// of a bit (Draco's edgebreaker spends 1-2 bits per face, positions more).
class DracoCounts {
 public:
  DracoCounts(const std::string& path, std::string_view b, std::uint64_t most = ~std::uint64_t(0)) : path_(path), b_(b), most_(most) {}
  void check() {
    if (b_.size() < 11 || b_.substr(0, 5) != "DRACO") return;  // the library says what is wrong
    const unsigned major = u8(), minor = (at_ = 6, u8());
    const unsigned type = u8(), method = u8();
    const unsigned flags = u16();
    version_ = major * 256 + minor;
    if (version_ >= 0x0103 && (flags & 0x8000)) {  // metadata (1.3 on): per attribute, then the geometry's
      const std::uint64_t n = count("attribute metadata", 2);
      for (std::uint64_t i = 0; i < n; ++i) {
        (void)varint();  // attribute id
        skip_metadata(0);
      }
      skip_metadata(0);
    }
    if (type != 1) return;  // a point cloud: refused by the caller
    if (method == 1) {      // edgebreaker
      (void)u8();           // traversal decoder
      if (version_ < 0x0202) (void)u32();  // new vertices
      bound(version_ < 0x0200 ? u32() : varint(), "vertices");
      bound(version_ < 0x0200 ? u32() : varint(), "faces");
    } else if (method == 0) {  // sequential
      bound(version_ < 0x0202 ? u32() : varint(), "faces");
      bound(version_ < 0x0202 ? u32() : varint(), "points");
    }
  }

 private:
  [[noreturn]] void fail(const std::string& why) const { throw InputError(path_, at_byte(at_), why); }
  unsigned u8() {
    if (at_ >= b_.size()) fail("Draco stream ends inside its header");
    return static_cast<unsigned char>(b_[at_++]);
  }
  unsigned u16() { const unsigned a = u8(); return a | u8() << 8; }
  std::uint64_t u32() {
    std::uint64_t v = 0;
    for (int k = 0; k < 4; ++k) v |= std::uint64_t(u8()) << (8 * k);
    return v;
  }
  std::uint64_t varint() {  // LEB128, as Draco's DecodeVarint
    std::uint64_t v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      const unsigned c = u8();
      v |= std::uint64_t(c & 0x7f) << shift;
      if (!(c & 0x80)) return v;
    }
    fail("Draco varint too long");
  }
  // A count of items of at least `min_bytes` each: no more than the bytes left can hold.
  std::uint64_t count(const char* what, std::size_t min_bytes) {
    const std::uint64_t n = varint();
    if (n > (b_.size() - at_) / min_bytes) fail(std::string("Draco ") + what + " count " + std::to_string(n) + " exceeds what the file holds");
    return n;
  }
  void skip_bytes(std::size_t n) {
    if (n > b_.size() - at_) fail("Draco metadata runs past the end of the file");
    at_ += n;
  }
  void skip_metadata(int depth) {
    if (depth > 32) fail("Draco metadata nested too deep");
    const std::uint64_t entries = count("metadata entry", 2);
    for (std::uint64_t i = 0; i < entries; ++i) {
      skip_bytes(u8());  // key
      skip_bytes(u8());  // value
    }
    const std::uint64_t subs = count("sub-metadata", 2);
    for (std::uint64_t i = 0; i < subs; ++i) {
      skip_bytes(u8());  // name
      skip_metadata(depth + 1);
    }
  }
  void bound(std::uint64_t n, const char* what) {
    if (n > most_) fail("Draco header declares " + std::to_string(n) + " " + what + ", more than the " + std::to_string(most_) + " expected");
    // With a count the caller expects, that bounds what Draco allocates (a skin's connectivity
    // alone codes a regular grid in far less than an eighth of a bit per face).
    const std::uint64_t limit = 64 * std::uint64_t(b_.size()) + 4096;
    if (most_ == ~std::uint64_t(0) && n > limit)
      fail("Draco header declares " + std::to_string(n) + " " + what + ", more than a " + std::to_string(b_.size()) +
           "-byte file can hold");
  }
  const std::string& path_;
  std::string_view b_;
  std::size_t at_ = 5;
  unsigned version_ = 0;
  std::uint64_t most_;
};

}  // namespace

void check_draco_counts(const std::string& name, std::string_view bytes, std::uint64_t most) { DracoCounts(name, bytes, most).check(); }

TriangleMesh read_drc_bytes(const std::string& path, std::string_view bytes) {
  if (bytes.empty()) throw InputError(path, at_byte(0), "empty file");
  DracoCounts(path, bytes).check();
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
  // Positions are numbers; a bool attribute's bytes need not be 0 or 1 (fuzz_drc: reading one as
  // bool is undefined behaviour inside Draco's conversion).
  if (pos->data_type() == draco::DT_BOOL || pos->data_type() == draco::DT_INVALID || pos->data_type() >= draco::DT_TYPES_COUNT)
    throw InputError(path, "", "Draco POSITION attribute is not numeric (data type " + std::to_string(int(pos->data_type())) + ")");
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
