// Stores written by zarr-python in diffusion_policy's ReplayBuffer layout (tests/formats/dp_replay_buffer.py),
// shared by the formats, ingest, tools and view tests.
#pragma once

#include <cstdint>
#include <cstdlib>
#include <string>

namespace omla::formats::testing {

// Episode lengths the script writes (its LENGTHS) and their sum.
constexpr int64_t kDpLengths[3] = {23, 31, 17};
constexpr int64_t kDpSteps = 71;

// True when /usr/bin/python3 has numpy, zarr and numcodecs (else tests skip with a message).
inline bool python_has_zarr_codecs() {
  return std::system("/usr/bin/python3 -c 'import numpy, zarr, numcodecs' >/dev/null 2>&1") == 0;
}

// Writes a replay buffer: mode pusht (img, state, keypoint, n_contacts, action), robomimic (two 64x64
// cameras, joint, gripper, eef, 7-d action: the small preset's inputs) or ours (our keys, no omla attributes).
inline bool write_dp_store(const std::string& mode, const std::string& path) {
  std::string cmd = "/usr/bin/python3 " + std::string(OMLA_SOURCE_DIR) + "/tests/formats/dp_replay_buffer.py " + mode +
                    " '" + path + "' >/dev/null";
  return std::system(cmd.c_str()) == 0;
}

// The script's values: low-dim[r, k] = r * 0.5 + k, action[r, k] = -r - k * 0.25, image = (2x + y + 3r + 80c) mod 256.
inline float dp_lowdim(int64_t row, int64_t k) { return float(row) * 0.5f + float(k); }
inline float dp_action(int64_t row, int64_t k) { return -float(row) - float(k) * 0.25f; }
inline uint8_t dp_pixel(int64_t row, int64_t y, int64_t x, int64_t c) {
  return uint8_t((2 * x + y + 3 * row + 80 * c) % 256);
}

}  // namespace omla::formats::testing
