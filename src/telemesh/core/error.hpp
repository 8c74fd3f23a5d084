// Errors are values (docs/CONTRIBUTING.md, "Errors and untrusted input"): a code for programs, a
// sentence for people.
#pragma once

#include <string>
#include <string_view>

namespace telemesh {

enum class ErrorCode {
  kInvalidArgument,  // a caller passed a value outside what the function accepts
  kNotFound,         // a file, field, sensor or frame that should exist does not
  kIo,               // the operating system refused a read or a write
  kCorrupt,          // bytes that do not follow their format (truncated, bad checksum, bad header)
  kUnsupported,  // a valid input that this build cannot handle (format variant, feature not built)
  kOutOfRange,   // a value that parses but is absurd (a 10^9 x 10^9 image, a negative depth scale)
  kInternal,     // a broken invariant inside telemesh: a bug
};

// The code's name as a lower-case word ("invalid argument", "not found", ...).
std::string_view ErrorCodeName(ErrorCode code);

// An error: the code, and a sentence that names the file, field and value involved, e.g.
// "rig.json: sensors[1].intrinsics.fx: -3 is not a positive focal length".
struct Error {
  ErrorCode code = ErrorCode::kInternal;
  std::string message;

  // "<code name>: <message>".
  std::string ToString() const;
  // A copy whose message is prefixed with `context` and ": " (e.g. the file name a lower layer did
  // not know).
  Error WithContext(std::string_view context) const;
};

}  // namespace telemesh
