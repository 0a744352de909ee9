// Hardy multiquadric RBF networks (eq. 3.1-3.5).
#include "kernels/rbf.hpp"

#include <Eigen/Dense>

namespace dermis {

struct RbfNetwork::Lu {
  Eigen::PartialPivLU<Eigen::MatrixXd> lu;
};

RbfNetwork::RbfNetwork() = default;
RbfNetwork::~RbfNetwork() = default;
RbfNetwork::RbfNetwork(RbfNetwork&&) noexcept = default;
RbfNetwork& RbfNetwork::operator=(RbfNetwork&&) noexcept = default;

bool RbfNetwork::train(const std::vector<Vec3>& centers, RbfMode mode) {
  centers_.clear();
  weights_.clear();
  lu_.reset();
  const std::size_t n = centers.size();
  if (n == 0) return false;
  std::vector<double> s(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < n; ++j)
      if (j != i) best = std::min(best, norm(centers[j] - centers[i]));
    if (n > 1 && !(best > 0)) return false;  // coincident centers
    s[i] = n > 1 ? best : 1.0;
  }
  Eigen::MatrixXd phi(n, n);
  for (std::size_t j = 0; j < n; ++j)
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 d = centers[j] - centers[i];
      phi(Eigen::Index(j), Eigen::Index(i)) = std::sqrt(dot(d, d) + s[i] * s[i]);
    }
  auto lu = std::make_unique<Lu>();
  lu->lu.compute(phi);
  if (!(std::fabs(lu->lu.determinant()) > 0) || !std::isfinite(lu->lu.rcond()) || lu->lu.rcond() < 1e-14) return false;
  centers_ = centers;
  stiffness_ = std::move(s);
  mode_ = mode;
  lu_ = std::move(lu);
  return true;
}

void RbfNetwork::set_targets(const std::vector<Vec3>& targets) {
  const std::size_t n = centers_.size();
  targets_ = targets;
  Eigen::MatrixXd rhs(n, 3);
  for (std::size_t j = 0; j < n; ++j) {
    const Vec3 t = mode_ == RbfMode::kPositions ? targets[j] : targets[j] - centers_[j];
    rhs(Eigen::Index(j), 0) = t.x;
    rhs(Eigen::Index(j), 1) = t.y;
    rhs(Eigen::Index(j), 2) = t.z;
  }
  const Eigen::MatrixXd w = lu_->lu.solve(rhs);  // eq. 3.5, the three networks at once
  weights_.resize(n);
  for (std::size_t i = 0; i < n; ++i) weights_[i] = {w(Eigen::Index(i), 0), w(Eigen::Index(i), 1), w(Eigen::Index(i), 2)};
}

Vec3 RbfNetwork::evaluate(const Vec3& x) const {
  Vec3 r = mode_ == RbfMode::kPositions ? Vec3{} : x;
  for (std::size_t i = 0; i < centers_.size(); ++i) {
    const Vec3 d = x - centers_[i];
    r += weights_[i] * std::sqrt(dot(d, d) + stiffness_[i] * stiffness_[i]);
  }
  return r;
}

void RbfNetwork::evaluate(Span<const float> xyz, Span<float> out) const {
  for (std::size_t k = 0; k + 2 < xyz.size(); k += 3) store3(out.data() + k, evaluate(load3(xyz.data() + k)));
}

double RbfNetwork::center_residual() const {
  double worst = 0;
  for (std::size_t j = 0; j < centers_.size(); ++j) worst = std::max(worst, norm(evaluate(centers_[j]) - targets_[j]));
  return worst;
}

}  // namespace dermis
