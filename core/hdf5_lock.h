// One process-wide lock for the HDF5 C library: Debian's libhdf5 is built serial (not thread-safe), and a
// reader that forks (ingest/hdf5_file.cpp attrs_json) must do so while no other thread is inside the library.
#pragma once

#include <mutex>

namespace omla {

// The lock every call into libhdf5 holds (recursive: an HDF5 helper may call another).
std::recursive_mutex& hdf5_mutex();

// Holds hdf5_mutex() for a scope.
using Hdf5Lock = std::lock_guard<std::recursive_mutex>;

}  // namespace omla
