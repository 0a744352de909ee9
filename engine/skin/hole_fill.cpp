#include "engine/skin/hole_fill.hpp"

#include <atomic>
#include <cmath>

#include "engine/parallel.hpp"
#include "kernels/rbf.hpp"

namespace dermis {

HoleFill fill_holes(const HoleTable& t, const std::vector<float>& rebuilt) {
  const std::size_t nh = t.holes.size();
  std::vector<float> xyz(3 * nh, 0.0f);
  std::vector<char> ok(nh, 0), idw(nh, 0);
  const auto at = [](const std::vector<float>& v, std::size_t i) { return Vec3{v[3 * i], v[3 * i + 1], v[3 * i + 2]}; };
  parallel_for(nh, 16, [&](const IndexRange& r) {
    RbfNetwork net;
    std::vector<Vec3> centers, targets;
    for (std::size_t k = r.begin(); k < r.end(); ++k) {
      if (!fillable(t, k)) continue;
      centers.clear();
      targets.clear();
      for (std::uint32_t j = t.offsets[k]; j < t.offsets[k + 1]; ++j) {
        centers.push_back(at(t.support_xyz, t.refs[j]));
        targets.push_back(at(rebuilt, t.refs[j]));
      }
      const Vec3 x = at(t.hole_xyz, k);
      Vec3 y;
      if (net.train(centers, RbfMode::kDisplacements)) {
        net.set_targets(targets);
        y = net.evaluate(x);
      }
      if (!(std::isfinite(y.x) && std::isfinite(y.y) && std::isfinite(y.z)) || centers.size() < 1 || net.size() == 0) {
        // Inverse-distance mean of the displacements.
        Vec3 sum;
        double wsum = 0;
        for (std::size_t j = 0; j < centers.size(); ++j) {
          const double w = 1.0 / std::max(1e-30, norm(centers[j] - x));
          sum += (targets[j] - centers[j]) * w;
          wsum += w;
        }
        y = x + sum * (1.0 / wsum);
        idw[k] = 1;
      }
      xyz[3 * k] = static_cast<float>(y.x);
      xyz[3 * k + 1] = static_cast<float>(y.y);
      xyz[3 * k + 2] = static_cast<float>(y.z);
      ok[k] = 1;
    }
  });
  HoleFill f;
  for (std::size_t k = 0; k < nh; ++k) {
    if (!ok[k]) {
      ++f.unfilled;
      continue;
    }
    f.inverse_distance += idw[k];
    f.vertices.push_back(t.holes[k]);
    f.xyz.insert(f.xyz.end(), xyz.begin() + 3 * k, xyz.begin() + 3 * k + 3);
  }
  return f;
}

}  // namespace dermis
