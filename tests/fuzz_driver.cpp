// A self-contained driver for the fuzz targets when libFuzzer is not available (gcc builds, CI): mutates
// the target's seed corpus at random for a time budget and calls LLVMFuzzerTestOneInput. A crash (a
// sanitizer report, a signal, an exception other than omla::Error) writes the input that caused it.
//   <target>_smoke [--seconds N] [--seed S] [--crash-file PATH] [--input FILE]
#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

#include "core/random.h"

#ifdef __SANITIZE_ADDRESS__
extern "C" void __sanitizer_set_death_callback(void (*callback)(void));
#endif

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);
// The target's seeds: a few valid inputs the mutations start from.
std::vector<std::vector<uint8_t>> fuzz_seed_corpus();

namespace {

const std::vector<uint8_t>* g_current = nullptr;  // the input being run
std::string g_crash_file = "fuzz-crash.bin";
pid_t g_driver_pid = 0;  // the process that runs the inputs (set first in main)

// async-signal-safe: write the input, say where, die with the signal. A process the target forked (ingest's
// HDF5 attribute reader) inherits these handlers: its crash is contained (the parent turns it into an
// omla::Error naming the file), so it leaves no crash file and is no failure of the run
void save_and_die(int sig) {
  if (::getpid() != g_driver_pid) {
    const char note[] = "fuzz: a child process of the target crashed (contained: its parent reports an error)\n";
    ssize_t ignored = ::write(2, note, sizeof note - 1);
    (void)ignored;
  } else if (g_current) {
    int fd = ::open(g_crash_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      ssize_t ignored = ::write(fd, g_current->data(), g_current->size());
      (void)ignored;
      ::close(fd);
    }
    const char note[] = "fuzz: crash; the input is in the --crash-file\n";
    ssize_t ignored = ::write(2, note, sizeof note - 1);
    (void)ignored;
  }
  if (sig == 0) return;  // the sanitizer's death callback: it exits itself
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

void save_input_only() { save_and_die(0); }

void mutate(std::vector<uint8_t>& v, omla::Rng& rng) {
  int edits = 1 + int(rng.below(4));
  for (int k = 0; k < edits && !v.empty(); ++k) {
    size_t at = size_t(rng.below(v.size()));
    switch (rng.below(6)) {
      case 0:
        v[at] ^= uint8_t(1u << rng.below(8));
        break;
      case 1:
        v[at] = uint8_t(rng.next());
        break;
      case 2:
        v.resize(at + 1);
        break;
      case 3:
        v.insert(v.begin() + long(at), uint8_t(rng.next()));
        break;
      case 4:
        if (v.size() > 3) v.erase(v.begin() + long(at));
        break;
      case 5: {  // interesting numbers in text
        static const char* tokens[] = {"-1", "0", "4294967296", "1e308", "null", "[]", "{}", "\"<f8\"", "99999999999"};
        std::string t = tokens[rng.below(9)];
        v.insert(v.begin() + long(at), t.begin(), t.end());
        break;
      }
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 5;
  uint64_t seed = 1;
  std::string input;
  g_driver_pid = ::getpid();
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--help") || !std::strcmp(argv[i], "-h")) {
      std::printf(
          "usage: %s [--seconds N] [--seed S] [--crash-file PATH] [--input FILE]\n"
          "mutates the target's seed corpus for N seconds (default 5); a crash writes its input to PATH "
          "(default fuzz-crash.bin) and exits with the signal; --input runs one saved input (a crash's)\n",
          argv[0]);
      return 0;
    }
    if (i + 1 >= argc) break;
    if (!std::strcmp(argv[i], "--seconds")) seconds = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--seed")) seed = std::strtoull(argv[++i], nullptr, 10);
    else if (!std::strcmp(argv[i], "--crash-file")) g_crash_file = argv[++i];
    else if (!std::strcmp(argv[i], "--input")) input = argv[++i];
  }
#ifdef __SANITIZE_ADDRESS__
  __sanitizer_set_death_callback(save_input_only);  // the sanitizer reports signals itself
#else
  for (int sig : {SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL}) ::signal(sig, save_and_die);
#endif
  std::set_terminate([] { save_and_die(SIGABRT); });
  if (!input.empty()) {
    std::vector<uint8_t> one;
    if (FILE* f = std::fopen(input.c_str(), "rb")) {
      for (int c; (c = std::fgetc(f)) != EOF;) one.push_back(uint8_t(c));
      std::fclose(f);
    }
    g_current = &one;
    LLVMFuzzerTestOneInput(one.data(), one.size());
    std::printf("fuzz: %s ran, no crash\n", input.c_str());
    return 0;
  }
  auto corpus = fuzz_seed_corpus();
  omla::Rng rng(seed);
  auto start = std::chrono::steady_clock::now();
  uint64_t runs = 0;
  for (auto& c : corpus) g_current = &c, LLVMFuzzerTestOneInput(c.data(), c.size()), ++runs;
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() < seconds) {
    auto v = corpus[rng.below(corpus.size())];
    mutate(v, rng);
    g_current = &v;
    LLVMFuzzerTestOneInput(v.data(), v.size());
    ++runs;
    if (runs % 64 == 0 && corpus.size() < 512) corpus.push_back(v);  // keep some mutants as new seeds
  }
  g_current = nullptr;
  std::printf("fuzz: %llu inputs in %.1f s, no crash\n", (unsigned long long)runs, seconds);
  return 0;
}
