#include "train/run_layout.h"

namespace omla::train {

bool method_writes_adapters(const std::string& method) { return method == "lora" || method == "omla"; }

}  // namespace omla::train
