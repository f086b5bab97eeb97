#include "core/hdf5_lock.h"

namespace omla {

std::recursive_mutex& hdf5_mutex() {
  static std::recursive_mutex m;
  return m;
}

}  // namespace omla
