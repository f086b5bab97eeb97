// The code version recorded with every run's outputs.
#pragma once

namespace omla {
const char* version();      // "0.1.0"
const char* git_version();  // `git describe` at configure time, "unknown" outside a checkout
}  // namespace omla
