// The one image preprocessing of every policy input: `omla ingest` (LIBERO and RealSense), closed-loop
// evaluation and `omla serve` all resize frames with this function, so a frame becomes the same bytes on
// every path. torch-free.
#pragma once

#include <cstdint>

namespace omla::formats {

// One (height, width, channels) row-major frame `src` to (out_height, out_width, channels) in `dst`: area
// interpolation (a plain copy when the size is already right), channel order kept as given (RGB stays RGB),
// then flipped vertically when `flip_vertical` (LIBERO's renders are stored upside down). uint8 for colour,
// float for depth. `dst` must not overlap `src`; channels 1 to 4.
void preprocess_frame(const uint8_t* src, int height, int width, int channels, uint8_t* dst, int out_height,
                      int out_width, bool flip_vertical = false);
void preprocess_frame(const float* src, int height, int width, int channels, float* dst, int out_height, int out_width,
                      bool flip_vertical = false);

}  // namespace omla::formats
