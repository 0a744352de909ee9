// Distance metrics: exact point-to-triangle distance and Metro-style statistics.
#pragma once

#include "kernels/types.hpp"

namespace dermis {

// Closest point to p on triangle (a, b, c) (Ericson, Real-Time Collision Detection, 5.1.5).
Vec3 closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);

// Running min / max / mean / RMS of a set of distances. Merge partial results with `merge`.
struct DistanceStats {
  std::size_t count = 0;
  double min = std::numeric_limits<double>::infinity();
  double max = 0;
  double sum = 0;
  double sum_sq = 0;
  void add(double d) {
    ++count;
    min = d < min ? d : min;
    max = d > max ? d : max;
    sum += d;
    sum_sq += d * d;
  }
  void merge(const DistanceStats& o) {
    count += o.count;
    min = o.min < min ? o.min : min;
    max = o.max > max ? o.max : max;
    sum += o.sum;
    sum_sq += o.sum_sq;
  }
  double mean() const { return count ? sum / double(count) : 0; }
  double rms() const { return count ? std::sqrt(sum_sq / double(count)) : 0; }
};

}  // namespace dermis
