// The one error convention: checks throw omla::Error; `main` prints it and exits non-zero.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace omla {

// An error a person can act on: what went wrong, and the file or field it concerns.
class Error : public std::runtime_error {
 public:
  Error(std::string what, std::string subject, std::string condition = "", std::string location = "")
      : std::runtime_error(what),
        subject_(std::move(subject)),
        condition_(std::move(condition)),
        location_(std::move(location)) {}

  const std::string& subject() const { return subject_; }      // file or field, may be empty
  const std::string& condition() const { return condition_; }  // failed check text, may be empty
  const std::string& location() const { return location_; }    // source file:line of the check

  // "<what> (<subject>)", the line `main` prints after "omla: error: ".
  std::string message() const {
    return subject_.empty() ? std::string(what()) : std::string(what()) + " (" + subject_ + ")";
  }

 private:
  std::string subject_;
  std::string condition_;
  std::string location_;
};

namespace detail {
[[noreturn]] inline void fail(const char* condition, const char* file, int line, const std::string& subject,
                              const std::string& what) {
  throw Error(what.empty() ? std::string("check failed: ") + condition : what, subject, condition,
              std::string(file) + ":" + std::to_string(line));
}
}  // namespace detail

}  // namespace omla

// OMLA_CHECK(cond, subject, message-stream): throws omla::Error naming `subject` (a file or field)
// with the streamed message, the condition text and the location.
//   OMLA_CHECK(n == want, path, "chunk " << key << " has " << n << " bytes, expected " << want);
#define OMLA_CHECK(cond, subject, msg)                                                      \
  do {                                                                                      \
    if (!(cond)) {                                                                          \
      std::ostringstream omla_check_stream_;                                                \
      omla_check_stream_ << msg;                                                            \
      ::omla::detail::fail(#cond, __FILE__, __LINE__, (subject), omla_check_stream_.str()); \
    }                                                                                       \
  } while (0)

// OMLA_FAIL(subject, message-stream): an unconditional OMLA_CHECK.
#define OMLA_FAIL(subject, msg) OMLA_CHECK(false, subject, msg)
