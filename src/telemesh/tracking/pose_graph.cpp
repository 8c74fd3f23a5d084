#include "telemesh/tracking/pose_graph.hpp"

#include <Eigen/Geometry>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>

namespace telemesh::tracking {
namespace {

using registration::Matrix6d;
using registration::TwistStep;
using registration::Vector6d;

// Robust edges use the Cauchy kernel on s^2 = r^T W r: its pull falls off as c^2 / s, so a wrong
// loop edge far from the odometry's consensus barely moves it (a Huber pull stays constant and, on
// a long soft odometry chain, still drags it most of the way). IRLS weight rho'(s^2).
double EdgeWeight(const PoseGraphEdge& e, double chi2, double c) {
  return e.robust ? 1.0 / (1.0 + chi2 / (c * c)) : 1.0;
}

// The cost an edge adds: 0.5 s^2, or Cauchy's 0.5 c^2 log(1 + s^2 / c^2).
double EdgeCost(const PoseGraphEdge& e, double chi2, double c) {
  return e.robust ? 0.5 * c * c * std::log1p(chi2 / (c * c)) : 0.5 * chi2;
}

}  // namespace

Vector6d PoseGraphResidual(const Transform3d& T_world_from, const Transform3d& T_world_to,
                           const Transform3d& T_from_to) {
  const Transform3d E = T_from_to.Inverse() * (T_world_from.Inverse() * T_world_to);
  const Eigen::AngleAxisd aa(E.R);
  Vector6d r;
  r.head<3>() = aa.angle() * aa.axis();
  r.tail<3>() = E.t;
  return r;
}

int PoseGraph::AddNode(const Transform3d& T_world_node) {
  poses_.push_back(T_world_node);
  return static_cast<int>(poses_.size()) - 1;
}

void PoseGraph::AddEdge(const PoseGraphEdge& edge) { edges_.push_back(edge); }

double PoseGraph::Cost(const PoseGraphConfig& config) const {
  double cost = 0;
  for (const PoseGraphEdge& e : edges_) {
    const Vector6d r = PoseGraphResidual(pose(e.from), pose(e.to), e.T_from_to);
    cost += EdgeCost(e, r.dot(e.information * r), config.robust_scale);
  }
  return cost;
}

PoseGraphResult PoseGraph::Optimise(const PoseGraphConfig& config) {
  PoseGraphResult result;
  result.initial_cost = result.final_cost = Cost(config);
  const int n = static_cast<int>(poses_.size());
  if (n < 2 || edges_.empty()) return result;
  // Unknowns: the left twists of nodes 1..n-1 (node 0 fixes the gauge).
  const int dim = 6 * (n - 1);
  double lambda = config.initial_lambda;
  double cost = result.final_cost;
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::VectorXd g(dim);
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver;
  for (int iter = 0; iter < config.max_iterations; ++iter) {
    ++result.iterations;
    // Normal equations with Jacobians by central differences on each node's left twist: the
    // residual is smooth and six-dimensional, so twelve evaluations per node and edge are cheap
    // next to the sparse solve and cannot disagree with PoseGraphResidual.
    triplets.clear();
    g.setZero();
    Eigen::VectorXd diag = Eigen::VectorXd::Zero(dim);
    for (const PoseGraphEdge& e : edges_) {
      const Vector6d r = PoseGraphResidual(pose(e.from), pose(e.to), e.T_from_to);
      const double w = EdgeWeight(e, r.dot(e.information * r), config.robust_scale);
      const Matrix6d W = w * e.information;
      Matrix6d J[2];
      const int node[2] = {e.from, e.to};
      constexpr double kEps = 1e-6;
      for (int s = 0; s < 2; ++s) {
        for (int k = 0; k < 6; ++k) {
          Vector6d d = Vector6d::Zero();
          d(k) = kEps;
          Transform3d Tp[2] = {pose(e.from), pose(e.to)}, Tm[2] = {pose(e.from), pose(e.to)};
          Tp[s] = TwistStep(d) * Tp[s];
          Tm[s] = TwistStep(-d) * Tm[s];
          J[s].col(k) = (PoseGraphResidual(Tp[0], Tp[1], e.T_from_to) -
                         PoseGraphResidual(Tm[0], Tm[1], e.T_from_to)) /
                        (2 * kEps);
        }
      }
      for (int a = 0; a < 2; ++a) {
        if (node[a] == 0) continue;
        const int ra = 6 * (node[a] - 1);
        g.segment<6>(ra) += J[a].transpose() * W * r;
        for (int b = 0; b < 2; ++b) {
          if (node[b] == 0) continue;
          const int rb = 6 * (node[b] - 1);
          const Matrix6d block = J[a].transpose() * W * J[b];
          for (int i = 0; i < 6; ++i)
            for (int j = 0; j < 6; ++j)
              if (block(i, j) != 0) triplets.emplace_back(ra + i, rb + j, block(i, j));
          if (a == b) diag.segment<6>(ra) += block.diagonal();
        }
      }
    }
    Eigen::SparseMatrix<double> H(dim, dim);
    H.setFromTriplets(triplets.begin(), triplets.end());
    bool improved = false;
    for (int attempt = 0; attempt < 8 && !improved; ++attempt) {
      Eigen::SparseMatrix<double> A = H;
      // Levenberg–Marquardt damping on the diagonal (Marquardt 1963), floored so that a node
      // without any constraint still has a solvable block.
      for (int i = 0; i < dim; ++i) A.coeffRef(i, i) += lambda * std::max(diag(i), 1e-9) + 1e-12;
      solver.compute(A);
      if (solver.info() != Eigen::Success) {
        lambda *= 10;
        continue;
      }
      const Eigen::VectorXd delta = solver.solve(-g);
      if (!delta.allFinite()) {
        lambda *= 10;
        continue;
      }
      std::vector<Transform3d> saved = poses_;
      for (int k = 1; k < n; ++k)
        poses_[static_cast<std::size_t>(k)] =
            TwistStep(delta.segment<6>(6 * (k - 1))) * poses_[static_cast<std::size_t>(k)];
      const double new_cost = Cost(config);
      if (new_cost < cost) {
        const double gain = (cost - new_cost) / std::max(cost, 1e-300);
        cost = new_cost;
        lambda = std::max(lambda / 10, 1e-12);
        improved = true;
        if (gain < config.stop_relative_cost) iter = config.max_iterations;
      } else {
        poses_ = std::move(saved);
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  result.final_cost = cost;
  return result;
}

}  // namespace telemesh::tracking
