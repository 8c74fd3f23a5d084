// When a robot's node updates go to the map (docs/fleet.md, "Sending policy"): seed 003
// Algorithm 2 with its equations (2) and (3) for ground nodes, and the non-ground rule (a node's
// points go when more than a maximum have been added since they last went). The paper works in
// its x-z plane; ours is the ENU x-y plane (z up).
#pragma once

#include <cstdint>
#include <map>
#include <vector>

#include <Eigen/Core>

#include "telemesh/fleet/types.hpp"

namespace telemesh::fleet {

struct SendingPolicyConfig {
  double node_size_m = kDefaultNodeSizeM;
  double medium_threshold = 0.5;  // Algorithm 2's Medium_Value
  double small_threshold = 0.1;   // Small_Value: a node the orthogonal line cuts, never sent
  std::uint32_t max_unsent_points = 4000;  // non-ground: send when more were added since the last
  // Our addition (the paper leaves a node's last update implicit): a node with unsent changes goes
  // once it is behind the robot's orthogonal line by more than a node, so the map gets its final
  // state.
  bool send_left_behind = true;
  // When > 0, "left behind" is instead: the node's centre farther than this from the robot. A
  // worker that reconstructs within a range R sets R plus half a node's diagonal: such a node
  // cannot change any more (a 360-degree Lidar keeps changing the nodes just behind the robot,
  // which the orthogonal line alone would send on every scan).
  double left_behind_m = 0;
};

// A robot's pose on the plane: position P and heading V = (cos yaw, sin yaw).
struct PlanarPose {
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  double yaw_rad = 0;
};

struct GroundNodeUpdate {
  NodeKey key;
  std::uint32_t triangles = 0;            // Number_Of_Triangles
  std::uint32_t max_triangles = 0;        // Maximum_Triangles (a full node)
  std::uint32_t estimated_triangles = 0;  // Estimated_Number_Of_Triangles (0: max_triangles)
};

// Equation (2): distance from the node centre c to the line through p perpendicular to v.
double OrthogonalLineDistance(const Eigen::Vector2d& v, const Eigen::Vector2d& p,
                              const Eigen::Vector2d& c);
// Equation (3): whether that line cuts the node of centre c and side s (a diagonal's corners lie
// on opposite sides: f1 f3 < 0 or f2 f4 < 0).
bool OrthogonalLineCutsNode(const Eigen::Vector2d& v, const Eigen::Vector2d& p,
                            const Eigen::Vector2d& c, double s);
// Estimated_Number_Of_Triangles as this project estimates it: max_triangles times the part of
// the node within `reach_m` of the robot (the ground a Lidar there can see), sampled 16 x 16.
std::uint32_t EstimatedTriangles(NodeKey key, double node_size_m, const Eigen::Vector2d& robot,
                                 double reach_m, std::uint32_t max_triangles);

// Per robot and node state (Never_Send_Data, Previous_Ratio, unsent changes). Thread-safety: one
// call at a time.
class SendingPolicy {
 public:
  explicit SendingPolicy(const SendingPolicyConfig& config = {}) : config_(config) {}
  const SendingPolicyConfig& config() const { return config_; }

  // Algorithm 2 for one update of a ground node by `robot` at `pose`: true = send it now.
  bool SendGround(std::uint32_t robot, const PlanarPose& pose, const GroundNodeUpdate& update);
  // The non-ground rule for `added` new points of a node: true = send the node's points now.
  bool SendPoints(std::uint32_t robot, NodeKey key, std::uint32_t added);
  // Nodes of `robot` with unsent changes that are now more than a node behind its orthogonal line
  // (send_left_behind), or all of them (`all`, e.g. when the robot stops); they count as sent.
  void TakeUnsent(std::uint32_t robot, const PlanarPose& pose, bool all, std::vector<NodeKey>& out);

 private:
  struct NodeState {
    bool never_sent = true;      // Never_Send_Data
    double previous_ratio = 0;   // Previous_Ratio
    bool ground_unsent = false;  // an update that Algorithm 2 held back
    double last_ratio = 0;       // of the last update seen
    std::uint32_t unsent_points = 0;
  };
  SendingPolicyConfig config_;
  std::map<std::pair<std::uint32_t, NodeKey>, NodeState> nodes_;
};

}  // namespace telemesh::fleet
