// omla info <store>: what a store holds.
#include <iostream>

#include "formats/store_info.h"
#include "tools/cli.h"

OMLA_VERB(info, 10) {
  auto* cmd =
      app.add_subcommand("info", "print a store's episodes, tasks, arrays, sizes on disk and compression ratios");
  auto store = std::make_shared<std::string>();
  cmd->add_option("store", *store, "episode store folder")->required();
  cmd->callback([store] { omla::formats::print_store_summary(omla::formats::summarize_store(*store), std::cout); });
}
