// The one error matcher of the test suite: a call must throw omla::Error, and its message must name what
// the user needs (the file or flag, and what is wrong).
#pragma once

#include <gtest/gtest.h>

#include <functional>
#include <initializer_list>
#include <string>

#include "core/check.h"

namespace omla::test {

// Runs fn; expects an omla::Error whose message() ("<what> (<subject>)") contains every one of `parts`.
inline void expect_error(const std::function<void()>& fn, std::initializer_list<std::string> parts) {
  try {
    fn();
    ADD_FAILURE() << "expected an omla::Error";
  } catch (const omla::Error& e) {
    for (auto& p : parts) EXPECT_NE(e.message().find(p), std::string::npos) << "'" << p << "' not in: " << e.message();
  }
}

// The same, as (subject part, message part): the error's subject names `subject_part`.
inline void expect_error(const std::function<void()>& fn, const std::string& subject_part,
                         const std::string& what_part = "") {
  try {
    fn();
    ADD_FAILURE() << "no error; expected one naming " << subject_part;
  } catch (const omla::Error& e) {
    EXPECT_NE(e.subject().find(subject_part), std::string::npos) << e.message();
    if (!what_part.empty()) {
      EXPECT_NE(std::string(e.what()).find(what_part), std::string::npos) << e.message();
    }
  }
}

}  // namespace omla::test
