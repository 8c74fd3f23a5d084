#include "telemesh/core/expected.hpp"

#include <gtest/gtest.h>

#include <memory>

namespace telemesh {
namespace {

Expected<int> Half(int v) {
  if (v % 2)
    return MakeError(ErrorCode::kInvalidArgument, "value " + std::to_string(v) + " is odd");
  return v / 2;
}

Expected<int> Quarter(int v) {
  TELEMESH_ASSIGN_OR_RETURN(int h, Half(v));
  TELEMESH_ASSIGN_OR_RETURN(int q, Half(h));
  return q;
}

Status CheckPositive(int v) {
  if (v <= 0) return MakeError(ErrorCode::kOutOfRange, "not positive");
  return {};
}

Status CheckBoth(int a, int b) {
  TELEMESH_RETURN_IF_ERROR(CheckPositive(a));
  TELEMESH_RETURN_IF_ERROR(CheckPositive(b));
  return {};
}

TEST(Error, TextsNameTheCodeAndTheProblem) {
  const Error e{ErrorCode::kCorrupt, "depth/000001.png: file is truncated"};
  EXPECT_EQ(e.ToString(), "corrupt input: depth/000001.png: file is truncated");
  EXPECT_EQ(e.WithContext("rig folder /x").message,
            "rig folder /x: depth/000001.png: file is truncated");
  EXPECT_EQ(e.WithContext("a").code, ErrorCode::kCorrupt);
  EXPECT_EQ(ErrorCodeName(ErrorCode::kNotFound), "not found");
  EXPECT_EQ(ErrorCodeName(ErrorCode::kOutOfRange), "out of range");
}

TEST(Expected, CarriesValueOrError) {
  auto ok = Half(8);
  ASSERT_TRUE(ok);
  EXPECT_EQ(*ok, 4);
  auto bad = Half(7);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(bad.error().message, "value 7 is odd");
  EXPECT_EQ(bad.value_or(-1), -1);
}

TEST(Expected, MacrosPropagateTheFirstError) {
  EXPECT_EQ(*Quarter(12), 3);
  ASSERT_FALSE(Quarter(6));
  EXPECT_EQ(Quarter(6).error().message, "value 3 is odd");
  EXPECT_TRUE(CheckBoth(1, 2));
  ASSERT_FALSE(CheckBoth(1, -2));
  EXPECT_EQ(CheckBoth(1, -2).error().code, ErrorCode::kOutOfRange);
}

TEST(Expected, HoldsMoveOnlyValues) {
  Expected<std::unique_ptr<int>> p = std::make_unique<int>(5);
  ASSERT_TRUE(p);
  std::unique_ptr<int> owned = std::move(p).value();
  EXPECT_EQ(*owned, 5);
}

// Reading the wrong side is a caller's bug: every build type (the tests run in Release, where
// assert is off) stops with the error's text instead of reading the other member of the variant.
TEST(ExpectedDeathTest, ValueOfAnErrorAbortsNamingIt) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_DEATH((void)Half(7).value(),
               "Expected::value\\(\\) on an error: invalid argument: value 7 is odd");
  EXPECT_DEATH((void)*Half(7), "value 7 is odd");
  EXPECT_DEATH((void)CheckBoth(1, -2).value(), "Expected::value\\(\\) on an error: out of range");
  EXPECT_DEATH((void)Half(8).error(), "Expected::error\\(\\) on a value");
  const Status ok;
  EXPECT_DEATH((void)ok.error(), "Expected::error\\(\\) on a value");
}

}  // namespace
}  // namespace telemesh
