// Expected<T>: a value or an Error, with the interface of C++23 std::expected<T, Error> that
// telemesh uses. The project keeps its own because the libFuzzer builds use clang 14, which cannot
// compile GCC 12's <expected>.
//
// Reading the value of an Expected that holds an error (or the error of one that holds a value) is
// a bug in the caller. It is checked in every build type, Release included: the process prints the
// error it found and aborts, rather than reading the wrong member of the variant.
#pragma once

#include <type_traits>
#include <utility>
#include <variant>

#include "telemesh/core/error.hpp"

namespace telemesh {

namespace expected_internal {
// Prints "Expected::value() on an error: <code>: <message>" (or, with error == nullptr,
// "Expected::error() on a value") to stderr and aborts. Out of line and cold: the checks that call
// it cost one predictable branch.
[[noreturn]] void FailAccess(const Error* error) noexcept;
}  // namespace expected_internal

// Wraps an Error to construct an Expected<T> in its error state: `return Unexpected(Error{...});`.
struct Unexpected {
  Error error;
  explicit Unexpected(Error e) : error(std::move(e)) {}
  Unexpected(ErrorCode code, std::string message) : error{code, std::move(message)} {}
};

template <typename T>
class [[nodiscard]] Expected {
 public:
  using value_type = T;

  template <typename U = T>
  requires std::is_constructible_v<T, U&&> &&
      (!std::is_same_v<std::remove_cvref_t<U>, Unexpected>)&&(
          !std::is_same_v<std::remove_cvref_t<U>, Expected>)Expected(U&& value)
      : state_(std::in_place_index<0>, std::forward<U>(value)) {}  // NOLINT: implicit by design
  Expected(Unexpected u)
      : state_(std::in_place_index<1>, std::move(u.error)) {}  // NOLINT: implicit by design

  bool has_value() const noexcept { return state_.index() == 0; }
  explicit operator bool() const noexcept { return has_value(); }

  // Preconditions: has_value() for value()/*/->, !has_value() for error(); checked in every build
  // (the process aborts naming the error).
  T& value() & {
    CheckValue();
    return *std::get_if<0>(&state_);
  }
  const T& value() const& {
    CheckValue();
    return *std::get_if<0>(&state_);
  }
  T&& value() && {
    CheckValue();
    return std::move(*std::get_if<0>(&state_));
  }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T&& operator*() && { return std::move(*this).value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  const Error& error() const& {
    CheckError();
    return *std::get_if<1>(&state_);
  }
  Error&& error() && {
    CheckError();
    return std::move(*std::get_if<1>(&state_));
  }

  template <typename U>
  T value_or(U&& fallback) const& {
    return has_value() ? value() : static_cast<T>(std::forward<U>(fallback));
  }

 private:
  void CheckValue() const noexcept {
    if (state_.index() != 0) [[unlikely]] {
      expected_internal::FailAccess(std::get_if<1>(&state_));
    }
  }
  void CheckError() const noexcept {
    if (state_.index() != 1) [[unlikely]] {
      expected_internal::FailAccess(nullptr);
    }
  }

  std::variant<T, Error> state_;
};

// Expected<void>: success or an Error.
template <>
class [[nodiscard]] Expected<void> {
 public:
  using value_type = void;
  Expected() = default;
  Expected(Unexpected u) : error_(std::move(u.error)), ok_(false) {}  // NOLINT: implicit by design

  bool has_value() const noexcept { return ok_; }
  explicit operator bool() const noexcept { return ok_; }
  void value() const {
    if (!ok_) [[unlikely]] {
      expected_internal::FailAccess(&error_);
    }
  }
  const Error& error() const& {
    if (ok_) [[unlikely]] {
      expected_internal::FailAccess(nullptr);
    }
    return error_;
  }
  Error&& error() && {
    if (ok_) [[unlikely]] {
      expected_internal::FailAccess(nullptr);
    }
    return std::move(error_);
  }

 private:
  Error error_{};
  bool ok_ = true;
};

using Status = Expected<void>;

// Shorthand for the error state.
inline Unexpected MakeError(ErrorCode code, std::string message) {
  return Unexpected(code, std::move(message));
}

}  // namespace telemesh

// Evaluates `expr` (an Expected); on error returns the error from the enclosing function.
#define TELEMESH_RETURN_IF_ERROR(expr)                                                         \
  do {                                                                                         \
    auto&& telemesh_status_ = (expr);                                                          \
    if (!telemesh_status_) return ::telemesh::Unexpected(std::move(telemesh_status_).error()); \
  } while (false)

#define TELEMESH_CONCAT_INNER_(a, b) a##b
#define TELEMESH_CONCAT_(a, b) TELEMESH_CONCAT_INNER_(a, b)
// TELEMESH_ASSIGN_OR_RETURN(auto x, Parse(...)); declares x from the value or returns the error.
#define TELEMESH_ASSIGN_OR_RETURN(decl, expr) \
  TELEMESH_ASSIGN_OR_RETURN_IMPL_(TELEMESH_CONCAT_(telemesh_expected_, __LINE__), decl, expr)
#define TELEMESH_ASSIGN_OR_RETURN_IMPL_(tmp, decl, expr)           \
  auto tmp = (expr);                                               \
  if (!tmp) return ::telemesh::Unexpected(std::move(tmp).error()); \
  decl = std::move(tmp).value()
