// `omla verify`: reads every committed chunk of a store and names what is wrong with it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace omla::formats {

struct VerifyReport {
  std::string path;
  int64_t arrays = 0;                 // arrays checked
  int64_t chunks = 0;                 // chunk files read
  uint64_t bytes = 0;                 // bytes read
  std::vector<std::string> problems;  // one line each, naming the array or chunk file; empty = sound
  std::vector<std::string> notes;     // what could not be checked (no manifest: a foreign or older store)
};

// Opens the store, then for every array: each chunk of the committed rows exists, has the size and
// CRC-32 its commit recorded (the chunk manifest), decodes, and (float columns) holds finite values.
// `threads` read chunks in parallel. Never throws for a damaged store: the damage is in `problems`.
VerifyReport verify_store(const std::string& path, int threads = 2);

}  // namespace omla::formats
