// The contact sheet: the first frame of every task of a suite from both cameras, labelled, as a PNG.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "sim/suite.h"

namespace omla::sim {

struct ContactSheetOptions {
  int width = 128;  // rendered image size (the policy's resolution)
  int height = 128;
  int scale = 2;       // nearest-neighbour upscaling on the sheet, so 128x128 pixels stay visible
  uint64_t seed = 0;   // the scene seed of every task's frame
  int columns = 2;     // tasks per row
  bool labels = true;  // task number and short instruction above each pair
};

// PNG bytes of the sheet. Throws omla::Error when rendering or encoding fails.
std::vector<uint8_t> contact_sheet_png(const SuiteSpec& suite, const ContactSheetOptions& options = {});
// Writes the sheet atomically to `path`.
void write_contact_sheet(const SuiteSpec& suite, const ContactSheetOptions& options, const std::string& path);

}  // namespace omla::sim
