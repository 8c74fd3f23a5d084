// Seed 003 section 3.3, Algorithm 2 and equations (2)-(3), in the ENU x-y plane (the paper's x-z).
#include "telemesh/fleet/sending_policy.hpp"

#include <algorithm>
#include <climits>
#include <cmath>

namespace telemesh::fleet {

double OrthogonalLineDistance(const Eigen::Vector2d& v, const Eigen::Vector2d& p,
                              const Eigen::Vector2d& c) {
  // Equation (2): |Vx Cx + Vz Cz - Vx Px - Vz Pz| / sqrt(Vx^2 + Vz^2).
  return std::abs(v.x() * c.x() + v.y() * c.y() - v.x() * p.x() - v.y() * p.y()) / v.norm();
}

bool OrthogonalLineCutsNode(const Eigen::Vector2d& v, const Eigen::Vector2d& p,
                            const Eigen::Vector2d& c, double s) {
  // Equation (3): the line's function at the four corners; a diagonal whose ends lie on opposite
  // sides crosses it.
  const double h = s / 2, vp = v.x() * p.x() + v.y() * p.y();
  const double f1 = v.x() * (c.x() - h) + v.y() * (c.y() - h) - vp;
  const double f2 = v.x() * (c.x() + h) + v.y() * (c.y() - h) - vp;
  const double f3 = v.x() * (c.x() + h) + v.y() * (c.y() + h) - vp;
  const double f4 = v.x() * (c.x() - h) + v.y() * (c.y() + h) - vp;
  return f1 * f3 < 0 || f2 * f4 < 0;
}

std::uint32_t EstimatedTriangles(NodeKey key, double node_size_m, const Eigen::Vector2d& robot,
                                 double reach_m, std::uint32_t max_triangles) {
  const Eigen::Vector2d o = NodeOrigin(key, node_size_m);
  int inside = 0;
  for (int j = 0; j < 16; ++j) {
    for (int i = 0; i < 16; ++i) {
      const Eigen::Vector2d q = o + node_size_m * Eigen::Vector2d(i + 0.5, j + 0.5) / 16.0;
      inside += (q - robot).norm() <= reach_m ? 1 : 0;
    }
  }
  return static_cast<std::uint32_t>(
      std::lround(static_cast<double>(max_triangles) * inside / 256.0));
}

bool SendingPolicy::SendGround(std::uint32_t robot, const PlanarPose& pose,
                               const GroundNodeUpdate& update) {
  NodeState& st = nodes_[{robot, update.key}];
  const double s = config_.node_size_m;
  const Eigen::Vector2d v(std::cos(pose.yaw_rad), std::sin(pose.yaw_rad));
  const Eigen::Vector2d c = NodeCentre(update.key, s);
  const double max_tri = std::max<std::uint32_t>(1, update.max_triangles);
  const double est_tri = update.estimated_triangles > 0 ? update.estimated_triangles : max_tri;
  // seed 003 Algorithm 2, line by line.
  const double ratio = update.triangles / max_tri;
  const double estimated_ratio = update.triangles / est_tri;
  st.last_ratio = ratio;
  double threshold = config_.medium_threshold;
  const bool intersection = OrthogonalLineCutsNode(v, pose.position, c, s);
  const double delta1 = (1 - st.previous_ratio) / 2;  // Dynamic_Increasing_Delta_1
  auto hold = [&] {
    st.ground_unsent = true;
    return false;
  };
  if (intersection) {
    if (st.never_sent) {
      threshold = config_.small_threshold;
    } else if (ratio - st.previous_ratio < delta1) {
      return hold();
    }
  }
  if (st.never_sent) {
    if (ratio < threshold || estimated_ratio < threshold) return hold();
    st.previous_ratio = ratio;
    st.never_sent = false;
  } else {
    const double delta2 = (1 - st.previous_ratio) / 4;  // Dynamic_Increasing_Delta_2
    if (ratio - st.previous_ratio < delta2) {
      const double dist = OrthogonalLineDistance(v, pose.position, c);
      if (dist < s && ratio > st.previous_ratio) {
        st.previous_ratio = ratio;
      } else {
        return hold();
      }
    }
    st.previous_ratio = ratio;
  }
  st.ground_unsent = false;
  return true;
}

bool SendingPolicy::SendPoints(std::uint32_t robot, NodeKey key, std::uint32_t added) {
  NodeState& st = nodes_[{robot, key}];
  st.unsent_points += added;
  if (st.unsent_points <= config_.max_unsent_points) return false;
  st.unsent_points = 0;
  return true;
}

void SendingPolicy::TakeUnsent(std::uint32_t robot, const PlanarPose& pose, bool all,
                               std::vector<NodeKey>& out) {
  out.clear();
  if (!all && !config_.send_left_behind) return;
  const double s = config_.node_size_m;
  const Eigen::Vector2d v(std::cos(pose.yaw_rad), std::sin(pose.yaw_rad));
  for (auto it = nodes_.lower_bound({robot, NodeKey{INT32_MIN, INT32_MIN}});
       it != nodes_.end() && it->first.first == robot; ++it) {
    NodeState& st = it->second;
    if (!st.ground_unsent && st.unsent_points == 0) continue;
    const Eigen::Vector2d c = NodeCentre(it->first.second, s);
    const bool behind =
        config_.left_behind_m > 0
            ? (c - pose.position).norm() > config_.left_behind_m
            : v.dot(c - pose.position) < 0 && OrthogonalLineDistance(v, pose.position, c) > s;
    if (!all && !behind) continue;
    if (st.ground_unsent) {
      // What went is the node's final state: Algorithm 2 continues from it.
      st.ground_unsent = false;
      st.never_sent = false;
      st.previous_ratio = st.last_ratio;
    }
    st.unsent_points = 0;
    out.push_back(it->first.second);
  }
}

}  // namespace telemesh::fleet
