#include "formats/codec.h"

#include <blosc.h>
#include <zstd.h>

#include <cstring>
#include <memory>
#include <vector>

#include "core/check.h"

namespace omla::formats {

namespace {

// blosc keeps global state for its non-ctx API; we use only the _ctx calls, which are thread-safe
const char* blosc_cname_or_throw(const std::string& cname, const std::string& subject) {
  static const char* known[] = {"blosclz", "lz4", "lz4hc", "zlib", "zstd"};
  for (const char* k : known)
    if (cname == k) return k;
  OMLA_FAIL(subject, "unknown blosc cname '" << cname << "' (expected blosclz, lz4, lz4hc, zlib or zstd)");
}

// one zstd context per thread, reused: ZSTD_compress/ZSTD_decompress allocate (and page-fault) a fresh
// ~1 MiB workspace per chunk; a reused context gives the same bytes
ZSTD_CCtx* thread_compression_context() {
  thread_local std::unique_ptr<ZSTD_CCtx, size_t (*)(ZSTD_CCtx*)> ctx(ZSTD_createCCtx(), ZSTD_freeCCtx);
  OMLA_CHECK(ctx != nullptr, "zstd", "cannot allocate a compression context");
  return ctx.get();
}

ZSTD_DCtx* thread_decompression_context() {
  thread_local std::unique_ptr<ZSTD_DCtx, size_t (*)(ZSTD_DCtx*)> ctx(ZSTD_createDCtx(), ZSTD_freeDCtx);
  OMLA_CHECK(ctx != nullptr, "zstd", "cannot allocate a decompression context");
  return ctx.get();
}

}  // namespace

Compressor Compressor::from_json(const nlohmann::json& j, const std::string& subject) {
  if (j.is_null()) return none();
  OMLA_CHECK(j.is_object() && j.contains("id") && j["id"].is_string(), subject,
             "compressor must be null or an object with an \"id\"");
  Compressor c;
  c.id = j["id"].get<std::string>();
  auto int_field = [&](const char* name, int fallback) {
    if (!j.contains(name)) return fallback;
    OMLA_CHECK(j[name].is_number_integer(), subject, "compressor field \"" << name << "\" must be an integer");
    return j[name].get<int>();
  };
  if (c.id == "zstd") {
    c.level = int_field("level", 1);
  } else if (c.id == "blosc") {
    c.level = int_field("clevel", 5);
    c.shuffle = int_field("shuffle", 1);
    c.blocksize = int_field("blocksize", 0);
    OMLA_CHECK(j.contains("cname") && j["cname"].is_string(), subject, "blosc compressor needs a \"cname\"");
    c.cname = j["cname"].get<std::string>();
    blosc_cname_or_throw(c.cname, subject);
    OMLA_CHECK(c.shuffle >= -1 && c.shuffle <= 2, subject, "blosc shuffle " << c.shuffle << " is not -1, 0, 1 or 2");
  } else {
    OMLA_FAIL(subject, "compressor '" << c.id << "' is not supported (use zstd, blosc or none)");
  }
  return c;
}

nlohmann::json Compressor::to_json() const {
  if (id == "none") return nullptr;
  if (id == "zstd") return {{"id", "zstd"}, {"level", level}};
  return {{"id", "blosc"}, {"cname", cname}, {"clevel", level}, {"shuffle", shuffle}, {"blocksize", blocksize}};
}

Compressor Compressor::parse(const std::string& text, const std::string& subject) {
  std::vector<std::string> parts;
  size_t start = 0;
  while (true) {
    size_t colon = text.find(':', start);
    parts.push_back(text.substr(start, colon - start));
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  // a level out of the codec's range is an error, not silently clamped by the library
  auto number = [&](const std::string& s, int lo, int hi) {
    OMLA_CHECK(!s.empty() && s.size() < 6 && s.find_first_not_of("-0123456789") == std::string::npos, subject,
               "compression level '" << s << "' is not a number");
    int level = std::stoi(s);
    OMLA_CHECK(
        level >= lo && level <= hi, subject,
        "codec '" << text << "': the " << parts[0] << " level must be " << lo << " to " << hi << ", got " << level);
    return level;
  };
  if (parts[0] == "none" && parts.size() == 1) return none();
  if (parts[0] == "zstd" && parts.size() <= 2) return zstd(parts.size() == 2 ? number(parts[1], -7, 22) : 3);
  if (parts[0] == "blosc" && parts.size() <= 3) {
    Compressor c = blosc(parts.size() >= 2 ? parts[1] : "zstd", parts.size() == 3 ? number(parts[2], 0, 9) : 5);
    blosc_cname_or_throw(c.cname, subject);
    return c;
  }
  OMLA_FAIL(subject, "codec '" << text << "' is not one of none, zstd[:level], blosc[:cname[:level]]");
}

std::string Compressor::str() const {
  if (id == "none") return "none";
  if (id == "zstd") return "zstd:" + std::to_string(level);
  return "blosc:" + cname + ":" + std::to_string(level);
}

std::vector<uint8_t> encode_chunk(const Compressor& c, const void* src, size_t size, int typesize) {
  std::vector<uint8_t> out;
  if (c.id == "none") {
    out.resize(size);
    if (size) std::memcpy(out.data(), src, size);
  } else if (c.id == "zstd") {
    // compressed into a per-thread scratch buffer, so the result is neither over-allocated nor zero-filled
    thread_local std::vector<uint8_t> scratch;
    if (scratch.size() < ZSTD_compressBound(size)) scratch.resize(ZSTD_compressBound(size));
    size_t n = ZSTD_compressCCtx(thread_compression_context(), scratch.data(), scratch.size(), src, size, c.level);
    OMLA_CHECK(!ZSTD_isError(n), "zstd", "compression failed: " << ZSTD_getErrorName(n));
    out.assign(scratch.begin(), scratch.begin() + std::ptrdiff_t(n));
  } else if (c.id == "blosc") {
    out.resize(size + BLOSC_MAX_OVERHEAD);
    int shuffle = c.shuffle < 0 ? (typesize > 1 ? BLOSC_SHUFFLE : BLOSC_BITSHUFFLE) : c.shuffle;
    int n = blosc_compress_ctx(c.level, shuffle, size_t(typesize), size, src, out.data(), out.size(),
                               blosc_cname_or_throw(c.cname, "blosc"), size_t(c.blocksize), 1);
    OMLA_CHECK(n > 0, "blosc", "compression failed (code " << n << ")");
    out.resize(size_t(n));
  } else {
    OMLA_FAIL(c.id, "unknown compressor");
  }
  return out;
}

void decode_chunk(const Compressor& c, const uint8_t* src, size_t size, void* dst, size_t expected,
                  const std::string& subject, int threads) {
  if (c.id == "none") {
    OMLA_CHECK(size == expected, subject, "raw chunk has " << size << " bytes, expected " << expected);
    if (size) std::memcpy(dst, src, size);
  } else if (c.id == "zstd") {
    unsigned long long content = ZSTD_getFrameContentSize(src, size);
    OMLA_CHECK(content != ZSTD_CONTENTSIZE_ERROR, subject, "chunk is not zstd data (corrupt or truncated)");
    OMLA_CHECK(content == ZSTD_CONTENTSIZE_UNKNOWN || content == expected, subject,
               "zstd chunk holds " << content << " bytes, expected " << expected);
    size_t n = ZSTD_decompressDCtx(thread_decompression_context(), dst, expected, src, size);
    OMLA_CHECK(!ZSTD_isError(n), subject, "corrupt zstd chunk: " << ZSTD_getErrorName(n));
    OMLA_CHECK(n == expected, subject, "zstd chunk decoded to " << n << " bytes, expected " << expected);
  } else if (c.id == "blosc") {
    size_t nbytes = 0;
    OMLA_CHECK(size >= BLOSC_MIN_HEADER_LENGTH && blosc_cbuffer_validate(src, size, &nbytes) == 0, subject,
               "chunk is not valid blosc data (corrupt or truncated, " << size << " bytes)");
    OMLA_CHECK(nbytes == expected, subject, "blosc chunk holds " << nbytes << " bytes, expected " << expected);
    int n = blosc_decompress_ctx(src, dst, expected, threads);
    OMLA_CHECK(n >= 0 && size_t(n) == expected, subject, "corrupt blosc chunk (decoder returned " << n << ")");
  } else {
    OMLA_FAIL(subject, "unknown compressor '" << c.id << "'");
  }
}

}  // namespace omla::formats
