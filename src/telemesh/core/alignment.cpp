#include "telemesh/core/alignment.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>

namespace telemesh {

SimilarityTransform Umeyama(std::span<const Eigen::Vector3d> src,
                            std::span<const Eigen::Vector3d> dst, bool with_scale) {
  // Umeyama 1991, "Least-squares estimation of transformation parameters between two point
  // patterns", eqs. 34-43.
  const auto n = static_cast<double>(src.size());
  Eigen::Vector3d mu_s = Eigen::Vector3d::Zero(), mu_d = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < src.size(); ++i) {
    mu_s += src[i];
    mu_d += dst[i];
  }
  mu_s /= n;
  mu_d /= n;
  Eigen::Matrix3d sigma = Eigen::Matrix3d::Zero();
  double var_s = 0;
  for (std::size_t i = 0; i < src.size(); ++i) {
    sigma += (dst[i] - mu_d) * (src[i] - mu_s).transpose();
    var_s += (src[i] - mu_s).squaredNorm();
  }
  sigma /= n;
  var_s /= n;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sigma, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0)
    S(2, 2) = -1;  // eq. 43: no reflection
  SimilarityTransform out;
  out.R = svd.matrixU() * S * svd.matrixV().transpose();
  out.s = with_scale && var_s > 0 ? (svd.singularValues().asDiagonal() * S).trace() / var_s : 1.0;
  out.t = mu_d - out.s * out.R * mu_s;
  return out;
}

}  // namespace telemesh
