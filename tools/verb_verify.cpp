// omla verify <store>: reads every committed chunk and names what is missing, altered or corrupt.
#include <iostream>

#include "core/check.h"
#include "core/file_io.h"
#include "formats/store_verify.h"
#include "tools/cli.h"

OMLA_VERB(verify, 12) {
  auto* cmd = app.add_subcommand(
      "verify", "check every chunk of a store against what its commits wrote (sizes, CRC-32, decoding, finite values)");
  struct Args {
    std::string store;
    int threads = 2;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("store", a->store, "episode store folder")->required();
  cmd->add_option("--threads", a->threads, "threads reading chunks")->check(omla::cli::AtLeast(1));
  cmd->callback([a] {
    // nothing there is a wrong path, not a damaged store
    OMLA_CHECK(omla::path_exists(a->store), a->store, "no store here (check the path)");
    auto r = omla::formats::verify_store(a->store, a->threads);
    for (auto& n : r.notes) std::cerr << "omla: note: " << n << "\n";
    for (auto& p : r.problems) std::cout << "damaged: " << p << "\n";
    std::cout << a->store << ": " << r.arrays << " arrays, " << r.chunks << " chunks, " << r.bytes / 1e6
              << " MB checked, " << r.problems.size() << (r.problems.size() == 1 ? " problem\n" : " problems\n");
    OMLA_CHECK(r.problems.empty(), a->store,
               "the store is damaged: " << r.problems.size() << " problems (listed above)");
  });
}
