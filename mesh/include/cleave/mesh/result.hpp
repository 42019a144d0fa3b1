/// @file result.hpp
/// @brief Expected failures as values: `Status` and `Result<T>`.
///
/// cleave's core throws no exceptions for bad input. An operation that can fail on the data it is
/// given returns a `Status` (or a `Result<T>` that holds either a value or a `Status`). The message is
/// one line that names the file (where there is one) and the problem, fit to print as is.
#pragma once

#include <optional>
#include <string>
#include <utility>

namespace cleave {

/// What went wrong, in categories a caller can branch on.
enum class ErrorCode {
  Ok = 0,
  NotFound,          ///< The file does not exist or cannot be opened.
  UnsupportedFormat, ///< No reader or writer for this format.
  ParseError,        ///< The file is malformed or truncated.
  EmptyMesh,         ///< The input holds no usable triangle.
  NonFiniteInput,    ///< A coordinate or parameter is NaN, infinite or beyond kMaxCoordinate.
  InvalidArgument,   ///< A parameter is out of its documented range.
  IoError,           ///< Writing failed (disk full, permissions, ...).
  Degenerate,        ///< The geometry cannot support the operation (zero volume, ...).
  Cancelled,         ///< The caller's Progress callback asked the call to stop.
};

/// Success, or an error code with a one-line message.
class Status {
public:
  Status() = default;
  Status(ErrorCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status ok() { return {}; }

  bool isOk() const { return code_ == ErrorCode::Ok; }
  explicit operator bool() const { return isOk(); }
  ErrorCode code() const { return code_; }
  const std::string& message() const { return message_; }

private:
  ErrorCode code_ = ErrorCode::Ok;
  std::string message_;
};

/// Either a value of type T or a failed Status.
///
/// Held as an optional value beside a status rather than as a std::variant: the variant's visitation
/// machinery, instantiated for every T an application touches, cost more to compile than the rest of
/// the type (bench/consumer_compile.sh).
template <class T> class Result {
public:
  Result(T value) : value_(std::move(value)) {}
  /// A failure. (An ok `status` still makes a result without a value: isOk() is false.)
  Result(Status status) : status_(std::move(status)) {}
  Result(ErrorCode code, std::string message) : status_(code, std::move(message)) {}

  bool isOk() const { return value_.has_value(); }
  explicit operator bool() const { return isOk(); }
  /// Precondition: isOk(). Throws std::bad_optional_access otherwise.
  T& value() & { return value_.value(); }
  const T& value() const& { return value_.value(); }
  T&& value() && { return std::move(value_).value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  /// The failure; an Ok status when the result holds a value.
  const Status& status() const { return status_; }

private:
  std::optional<T> value_;
  Status status_;
};

} // namespace cleave
