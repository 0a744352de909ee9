// Radial basis function networks for surface deformation (Soon 2006, section 3.2.2).
//
// One network per coordinate, R_k(x) = sum_i W_k,i phi_i(x) (eq. 3.1), with the Hardy
// multiquadric phi_i(x) = sqrt(|x - x_i|^2 + s_i^2) (eq. 3.2) and the stiffness
// s_i = min_{j != i} |x_j - x_i| (eq. 3.3, after Eck 1991). Training builds the N x N matrix
// Phi_ji = phi_i(x_j) (eq. 3.4) and factors it once (LU with partial pivoting); the weights for
// target points X' are W_k = Phi^-1 X'_k (eq. 3.5), so R(x_j) = X'_j exactly.
//
// Mode kPositions is the thesis's: the networks interpolate the target positions themselves.
// Mode kDisplacements interpolates X'_j - x_j and adds x: the identity is reproduced exactly
// away from the centers (an option, not the thesis's formulation).
#pragma once

#include <memory>
#include <vector>

#include "kernels/types.hpp"

namespace dermis {

enum class RbfMode : std::uint8_t { kPositions = 0, kDisplacements = 1 };

class RbfNetwork {
 public:
  // `centers`: N >= 1 distinct points. Returns false (and leaves the network empty) when two
  // centers coincide or the matrix is singular.
  bool train(const std::vector<Vec3>& centers, RbfMode mode = RbfMode::kPositions);
  // Sets the weights for the targets of the centers (same count and order). Requires train().
  void set_targets(const std::vector<Vec3>& targets);
  Vec3 evaluate(const Vec3& x) const;
  // Evaluates n packed xyz points into out (3 n floats).
  void evaluate(Span<const float> xyz, Span<float> out) const;
  std::size_t size() const { return centers_.size(); }
  const std::vector<double>& stiffness() const { return stiffness_; }
  // Largest |R(x_j) - X'_j| over the centers (a check of the solve).
  double center_residual() const;

  RbfNetwork();
  ~RbfNetwork();
  RbfNetwork(RbfNetwork&&) noexcept;
  RbfNetwork& operator=(RbfNetwork&&) noexcept;

 private:
  struct Lu;
  std::vector<Vec3> centers_, targets_;
  std::vector<double> stiffness_;
  std::vector<Vec3> weights_;  // W_1,i, W_2,i, W_3,i per center
  RbfMode mode_ = RbfMode::kPositions;
  std::unique_ptr<Lu> lu_;
};

}  // namespace dermis
