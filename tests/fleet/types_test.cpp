#include "telemesh/fleet/types.hpp"

#include <gtest/gtest.h>

namespace telemesh::fleet {
namespace {

TEST(NodeGrid, KeysTileThePlaneAndNamesAreStable) {
  const double s = kDefaultNodeSizeM;
  EXPECT_EQ(NodeKeyAt(0.0, 0.0, s), (NodeKey{0, 0}));
  EXPECT_EQ(NodeKeyAt(-0.01, 12.71, s), (NodeKey{-1, 1}));
  const NodeKey k{-3, 12};
  const Eigen::Vector2d c = NodeCentre(k, s);
  EXPECT_EQ(NodeKeyAt(c.x(), c.y(), s), k);
  EXPECT_NEAR(NodeOrigin(k, s).x(), -38.1, 1e-9);
  EXPECT_EQ(NodeName(k), "-3_12");
  EXPECT_EQ(ScanName({2, 1043}), "2:1043");
}

}  // namespace
}  // namespace telemesh::fleet
