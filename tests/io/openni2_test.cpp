// OpenNI2 without a device: a live URI fails naming openni2, a missing or corrupt .oni names the
// file; a build without OpenNI2 says so.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "support/test_data.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/openni2.hpp"
#include "telemesh/io/source.hpp"

// OpenNI2's device drivers (loaded by OpenNI::initialize) keep small allocations from device
// enumeration until the process ends; they are not telemesh's, so LeakSanitizer (the ASan pass of
// scripts/test) is told to ignore them.
extern "C" const char* __lsan_default_suppressions() {
  return "leak:libPS1080\nleak:libPSLink\nleak:libOpenNI2\nleak:libOniFile\nleak:libDummyDevice\n";
}

namespace telemesh::io {
namespace {
using ::testing::HasSubstr;

TEST(OpenNi2, NoDeviceIsAClearError) {
  auto s = OpenSource("openni2://");
  if (s) GTEST_SKIP() << "an OpenNI2 device is connected: " << (*s)->Describe();
  EXPECT_THAT(s.error().message, HasSubstr("openni2://"));
  if (OpenNi2Supported()) {
    EXPECT_EQ(s.error().code, ErrorCode::kNotFound);
    EXPECT_THAT(s.error().message, HasSubstr("no OpenNI2 device"));
  } else {
    EXPECT_EQ(s.error().code, ErrorCode::kUnsupported);
    EXPECT_THAT(s.error().message, HasSubstr("this build has no OpenNI2 support"));
  }
  auto bad_uri = OpenSource("openni2://no-such-device-uri");
  ASSERT_FALSE(bad_uri);
  EXPECT_THAT(bad_uri.error().message, HasSubstr("no-such-device-uri"));
}

TEST(OpenNi2, MissingOrCorruptOniNamesTheFile) {
  telemesh::testing::ScratchDir tmp;
  const auto missing = tmp.path() / "absent.oni";
  auto a = OpenSource(missing);
  ASSERT_FALSE(a);
  EXPECT_THAT(a.error().message, HasSubstr("absent.oni"));
  EXPECT_EQ(a.error().code, ErrorCode::kNotFound);
  auto a2 = OpenSource("oni://" + missing.string());
  ASSERT_FALSE(a2);
  EXPECT_THAT(a2.error().message, HasSubstr("absent.oni"));

  const auto junk = tmp.path() / "junk.oni";
  ASSERT_TRUE(
      WriteFileAtomic(junk, std::string_view("not an OpenNI recording, just some bytes\n")));
  EXPECT_EQ(*DetectSourceFormat(junk), "openni2");
  auto b = OpenSource(junk);
  ASSERT_FALSE(b);
  EXPECT_THAT(b.error().message, HasSubstr("junk.oni"));
  EXPECT_THAT(b.error().message,
              HasSubstr(OpenNi2Supported() ? "not a readable OpenNI2 .oni recording"
                                           : "this build has no OpenNI2 support"));
}

}  // namespace
}  // namespace telemesh::io
