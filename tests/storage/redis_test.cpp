// Redis URL parsing: every part, and errors that name the part without the password.
#include "telemesh/storage/redis.hpp"

#include <gtest/gtest.h>

namespace telemesh::storage {
namespace {

TEST(RedisUrlTest, ParsesHostPortUserPasswordAndDatabase) {
  auto plain = ParseRedisUrl("redis://10.0.0.5:6380");
  ASSERT_TRUE(plain) << plain.error().ToString();
  EXPECT_EQ(plain->host, "10.0.0.5");
  EXPECT_EQ(plain->port, 6380);
  EXPECT_EQ(plain->db, 0);
  EXPECT_TRUE(plain->user.empty());
  EXPECT_TRUE(plain->password.empty());
  EXPECT_EQ(plain->display, "redis://10.0.0.5:6380/0");

  auto full = ParseRedisUrl("redis://fleet:p@ss:w@redis.local:7000/3");
  ASSERT_TRUE(full) << full.error().ToString();
  EXPECT_EQ(full->user, "fleet");
  EXPECT_EQ(full->password, "p@ss:w");  // the last '@' ends the user-info part
  EXPECT_EQ(full->host, "redis.local");
  EXPECT_EQ(full->port, 7000);
  EXPECT_EQ(full->db, 3);
  EXPECT_EQ(full->display, "redis://fleet:***@redis.local:7000/3");

  auto password_only = ParseRedisUrl("redis://:secret@localhost");
  ASSERT_TRUE(password_only);
  EXPECT_TRUE(password_only->user.empty());
  EXPECT_EQ(password_only->password, "secret");
  EXPECT_EQ(password_only->port, 6379);
  EXPECT_EQ(password_only->display.find("secret"), std::string::npos);
}

TEST(RedisUrlTest, ErrorsNameTheBadPart) {
  auto scheme = ParseRedisUrl("http://localhost:6379");
  ASSERT_FALSE(scheme);
  EXPECT_NE(scheme.error().message.find("http://localhost:6379"), std::string::npos);
  auto hidden = ParseRedisUrl("rediss://u:topsecret@host:1");
  ASSERT_FALSE(hidden);
  EXPECT_EQ(hidden.error().message.find("topsecret"), std::string::npos) << hidden.error().message;
  auto port = ParseRedisUrl("redis://host:0");
  ASSERT_FALSE(port);
  EXPECT_NE(port.error().message.find("port '0'"), std::string::npos) << port.error().message;
  auto db = ParseRedisUrl("redis://host:1/-1");
  ASSERT_FALSE(db);
  EXPECT_NE(db.error().message.find("'-1'"), std::string::npos) << db.error().message;
  auto host = ParseRedisUrl("redis://:6379");
  ASSERT_FALSE(host);
  EXPECT_NE(host.error().message.find("no host"), std::string::npos) << host.error().message;
}

}  // namespace
}  // namespace telemesh::storage
