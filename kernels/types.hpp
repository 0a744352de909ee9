// Scalar, index and view types shared by every layer of dermis.
//
// Positions are stored as float (the precision of the scans' own files); kernels
// compute in double. Global vertex and triangle indices are 32-bit for now
// (4.29e9 elements); the aliases below are the one place that would change.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace dermis {

using VertexIndex = std::uint32_t;    // index into a mesh's vertex array
using TriangleIndex = std::uint32_t;  // index into a mesh's triangle array
constexpr TriangleIndex kNoTriangle = std::numeric_limits<TriangleIndex>::max();

// An index into one kind of array that does not mix with an index into another (Draco's
// IndexType): made explicitly from its value, compared only with its own kind. For the places
// where two meshes' indices meet (the control as given and the control subdivided; a scan's
// vertices and a rebuilt scan's), where a plain uint32_t would let one pass for the other.
template <class Tag>
class TypedIndex {
 public:
  using value_type = std::uint32_t;
  constexpr TypedIndex() = default;
  constexpr explicit TypedIndex(value_type v) : v_(v) {}
  constexpr value_type value() const { return v_; }
  constexpr bool operator==(TypedIndex o) const { return v_ == o.v_; }
  constexpr bool operator!=(TypedIndex o) const { return v_ != o.v_; }
  constexpr bool operator<(TypedIndex o) const { return v_ < o.v_; }

 private:
  value_type v_ = std::numeric_limits<value_type>::max();
};

struct BaseTriangleTag;
struct SubTriangleTag;
struct OutputVertexTag;
using BaseTriangle = TypedIndex<BaseTriangleTag>;  // a triangle of the control as given
using SubTriangle = TypedIndex<SubTriangleTag>;    // a triangle of the control Loop-subdivided
using OutputVertex = TypedIndex<OutputVertexTag>;  // a vertex of a rebuilt (compacted) scan
// A scan vertex left out of a rebuild (unmapped): its own sentinel, not the triangles' one.
constexpr OutputVertex kRemovedVertex{std::numeric_limits<std::uint32_t>::max()};

// Loop subdivision (kernels/loop_subdivision.hpp) numbers the 4^levels children of base triangle t
// consecutively from t * 4^levels: the first child, and the parent of a subdivided triangle.
constexpr std::uint64_t children_per_triangle(int levels) { return std::uint64_t(1) << (2 * levels); }
constexpr SubTriangle first_child(BaseTriangle t, int levels) {
  return SubTriangle(static_cast<std::uint32_t>(std::uint64_t(t.value()) * children_per_triangle(levels)));
}
constexpr BaseTriangle parent_of(SubTriangle t, int levels) {
  return BaseTriangle(static_cast<std::uint32_t>(std::uint64_t(t.value()) >> (2 * levels)));
}

// An allocator whose value-less construct() default-initializes: resize() of a vector of floats
// or indices leaves the new elements unwritten instead of zeroing them. For the large arrays a
// kernel fills completely, in parallel: zeroing first would touch every page twice, once on a
// single thread. Elements with a constructor (Vec3) are still constructed.
template <class T>
struct DefaultInitAllocator : std::allocator<T> {
  template <class U>
  struct rebind {
    using other = DefaultInitAllocator<U>;
  };
  DefaultInitAllocator() = default;
  template <class U>
  DefaultInitAllocator(const DefaultInitAllocator<U>&) noexcept {}
  template <class U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... A>
  void construct(U* p, A&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<A>(args)...);
  }
};
// A vector whose resize(n) does not initialize trivial elements (resize(n, value) and the
// (n, value) constructor still do).
template <class T>
using Buffer = std::vector<T, DefaultInitAllocator<T>>;

// A non-owning view of a contiguous array (C++17 has no std::span).
template <class T>
class Span {
 public:
  constexpr Span() = default;
  constexpr Span(T* data, std::size_t size) : data_(data), size_(size) {}
  template <class U, class A, class = std::enable_if_t<std::is_convertible_v<U (*)[], T (*)[]>>>
  Span(std::vector<U, A>& v) : data_(v.data()), size_(v.size()) {}
  template <class U, class A, class = std::enable_if_t<std::is_convertible_v<const U (*)[], T (*)[]>>>
  Span(const std::vector<U, A>& v) : data_(v.data()), size_(v.size()) {}
  constexpr T* data() const { return data_; }
  constexpr std::size_t size() const { return size_; }
  constexpr bool empty() const { return size_ == 0; }
  constexpr T& operator[](std::size_t i) const { return data_[i]; }
  constexpr T* begin() const { return data_; }
  constexpr T* end() const { return data_ + size_; }
  constexpr Span subspan(std::size_t offset, std::size_t count) const { return {data_ + offset, count}; }

 private:
  T* data_ = nullptr;
  std::size_t size_ = 0;
};

struct Vec3 {
  double x = 0, y = 0, z = 0;
  constexpr Vec3() = default;
  constexpr Vec3(double x_, double y_, double z_) : x(x_), y(y_), z(z_) {}
  constexpr Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  constexpr Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  constexpr Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
  constexpr Vec3 operator-() const { return {-x, -y, -z}; }
  Vec3& operator+=(const Vec3& o) { x += o.x; y += o.y; z += o.z; return *this; }
  Vec3& operator-=(const Vec3& o) { x -= o.x; y -= o.y; z -= o.z; return *this; }
  Vec3& operator*=(double s) { x *= s; y *= s; z *= s; return *this; }
  constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
};
constexpr Vec3 operator*(double s, const Vec3& v) { return v * s; }
constexpr double dot(const Vec3& a, const Vec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
constexpr Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }
inline Vec3 normalized(const Vec3& a) {
  const double n = norm(a);
  return n > 0 ? a * (1.0 / n) : Vec3{};
}

// Loads and stores of packed float xyz triples.
inline Vec3 load3(const float* p) { return {p[0], p[1], p[2]}; }
inline Vec3 load3(const float* base, std::size_t i) { return load3(base + 3 * i); }
inline void store3(float* p, const Vec3& v) {
  p[0] = static_cast<float>(v.x); p[1] = static_cast<float>(v.y); p[2] = static_cast<float>(v.z);
}

// Axis-aligned box over float positions.
struct Box3 {
  float lo[3] = {std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
                 std::numeric_limits<float>::max()};
  float hi[3] = {-std::numeric_limits<float>::max(), -std::numeric_limits<float>::max(),
                 -std::numeric_limits<float>::max()};
  void extend(const float* p) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = p[k] < lo[k] ? p[k] : lo[k];
      hi[k] = p[k] > hi[k] ? p[k] : hi[k];
    }
  }
  void extend(const Box3& b) { extend(b.lo); extend(b.hi); }
  bool valid() const { return lo[0] <= hi[0] && lo[1] <= hi[1] && lo[2] <= hi[2]; }
  double diagonal() const {
    if (!valid()) return 0;
    const double dx = double(hi[0]) - lo[0], dy = double(hi[1]) - lo[1], dz = double(hi[2]) - lo[2];
    return std::sqrt(dx * dx + dy * dy + dz * dz);
  }
  bool contains(const float* p) const {
    return p[0] >= lo[0] && p[0] <= hi[0] && p[1] >= lo[1] && p[1] <= hi[1] && p[2] >= lo[2] && p[2] <= hi[2];
  }
};

// Bounding box of n packed xyz positions.
inline Box3 bounding_box(Span<const float> xyz) {
  Box3 b;
  for (std::size_t i = 0; i + 2 < xyz.size(); i += 3) b.extend(xyz.data() + i);
  return b;
}

}  // namespace dermis
