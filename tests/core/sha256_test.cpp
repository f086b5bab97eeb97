#include "core/sha256.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <string>

#include "core/file_io.h"
#include "tests/scratch_dir.h"

namespace omla {

TEST(Sha256, KnownVectors) {
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(sha256_hex(std::string(1000000, 'a')), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256, LongInputsInOddPiecesMatchKnownDigests) {
  // many whole blocks at once (the SHA-NI path where the CPU has it) and pieces that split blocks
  std::string a(1000000, 'a');
  Sha256 s;
  for (size_t at = 0; at < a.size();) {
    size_t n = std::min(a.size() - at, size_t(1 + (at * 7919) % 5000));
    s.update(a.data() + at, n);
    at += n;
  }
  EXPECT_EQ(s.hex_digest(), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  // digests from Python's hashlib: a message that is no whole number of blocks, and 3 MiB of varied bytes
  std::string m;
  for (int i = 0; i < 8192; ++i) m += "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
  EXPECT_EQ(sha256_hex(m), "9152639de46f2306b74cd6696165435ecbccd462392bb8e5ee2372680048577f");
  std::string b(size_t(3) << 20, '\0');
  for (size_t i = 0; i < b.size(); ++i) b[i] = char((i * i + 7 * i) % 251);
  EXPECT_EQ(sha256_hex(b), "63cc1f984b4bc2615d76a57267d6b1c547af96712b8e1a267e7322f245e13c4e");
}

TEST(Sha256, IncrementalEqualsOneShot) {
  std::string text;
  for (int i = 0; i < 1000; ++i) text += char('a' + i % 26);
  for (size_t split : {0, 1, 63, 64, 65, 500, 999}) {
    Sha256 s;
    s.update(text.substr(0, split));
    s.update(text.substr(split));
    EXPECT_EQ(s.hex_digest(), sha256_hex(text)) << split;
  }
}

// the ingest's re-run check hashes a file's first MiB apart: a limit hashes exactly that prefix, and a limit past
// the end the whole file
TEST(Sha256, AFilesFirstBytesHashAsThatPrefix) {
  test::ScratchDir dir{"sha256_file"};
  std::string b((size_t(5) << 19) + 123, '\0');  // 2.5 MiB and a bit: pieces of 1 MiB, then a partial one
  for (size_t i = 0; i < b.size(); ++i) b[i] = char((i * 31 + i / 7) % 253);
  write_file_atomic(dir.path("f"), b);
  for (uint64_t limit : {uint64_t(0), uint64_t(1), uint64_t(1) << 20, (uint64_t(1) << 20) + 5, uint64_t(b.size())})
    EXPECT_EQ(sha256_file(dir.path("f"), limit), sha256_hex(b.substr(0, size_t(limit)))) << limit;
  EXPECT_EQ(sha256_file(dir.path("f"), uint64_t(b.size()) * 3), sha256_hex(b));
  EXPECT_EQ(sha256_file(dir.path("f")), sha256_hex(b));
}

}  // namespace omla
