// A redis-server for tests: started on 127.0.0.1 and a free port with its data in a scratch folder,
// killed (and waited for) when the object dies. Every wait has a hard timeout.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <string>
#include <vector>

#include "support/test_data.hpp"

namespace telemesh::testing {

struct RedisServerOptions {
  bool append_only = false;            // --appendonly yes --appendfsync always
  std::string password;                // --requirepass
  std::string acl_user, acl_password;  // an ACL user with every permission
};

class RedisServer {
 public:
  static constexpr const char* kBinary = "/usr/bin/redis-server";
  static bool Available();

  explicit RedisServer(RedisServerOptions options = {});
  ~RedisServer();
  RedisServer(const RedisServer&) = delete;
  RedisServer& operator=(const RedisServer&) = delete;

  // Whether the server answered PING; `error()` says why not.
  bool ok() const { return pid_ > 0; }
  const std::string& error() const { return error_; }
  int port() const { return port_; }
  // redis://127.0.0.1:<port> (no credentials).
  std::string url() const;

  // SIGKILL (no shutdown save) and wait; then Start() again on the same port and folder. The server
  // is killed when the thread that started it ends (PR_SET_PDEATHSIG): start it from the test's.
  void Kill();
  bool Start();

 private:
  RedisServerOptions options_;
  ScratchDir dir_;
  int port_ = 0;
  pid_t pid_ = -1;
  std::string error_;
};

}  // namespace telemesh::testing

// Skips (as skipped, not passed) when /usr/bin/redis-server is absent.
#define TELEMESH_REQUIRE_REDIS()                      \
  if (!::telemesh::testing::RedisServer::Available()) \
  GTEST_SKIP() << ::telemesh::testing::RedisServer::kBinary << " not installed"
