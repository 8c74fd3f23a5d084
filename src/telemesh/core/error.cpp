#include "telemesh/core/error.hpp"

#include <cstdio>
#include <cstdlib>

#include <fmt/format.h>

namespace telemesh {

std::string_view ErrorCodeName(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument:
      return "invalid argument";
    case ErrorCode::kNotFound:
      return "not found";
    case ErrorCode::kIo:
      return "i/o error";
    case ErrorCode::kCorrupt:
      return "corrupt input";
    case ErrorCode::kUnsupported:
      return "unsupported";
    case ErrorCode::kOutOfRange:
      return "out of range";
    case ErrorCode::kInternal:
      return "internal error";
  }
  return "unknown error";
}

std::string Error::ToString() const { return fmt::format("{}: {}", ErrorCodeName(code), message); }

Error Error::WithContext(std::string_view context) const {
  return Error{code, fmt::format("{}: {}", context, message)};
}

}  // namespace telemesh

namespace telemesh::expected_internal {

void FailAccess(const Error* error) noexcept {
  // A bug in the caller, reported whatever the build type (a library otherwise never prints).
  if (error != nullptr) {
    std::fprintf(stderr, "telemesh: Expected::value() on an error: %s\n",
                 error->ToString().c_str());
  } else {
    std::fprintf(stderr, "telemesh: Expected::error() on a value\n");
  }
  std::fflush(stderr);
  std::abort();
}

}  // namespace telemesh::expected_internal
