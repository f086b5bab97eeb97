// Helpers of the tests that read feature caches: hand-written caches without running an encoder, and
// the check that an error names what to fix.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "core/check.h"
#include "features/cache_reader.h"
#include "formats/dtype.h"
#include "formats/episode_store.h"
#include "formats/zarr_array.h"
#include "formats/zarr_group.h"
#include "tests/expect_error.h"

namespace omla::features::testing {

// Writes features/<id>'s attributes as cache_features does: covering the store's first
// `episodes_done` episodes (-1 = all, so the cache is complete and current).
inline void write_cache_header(const std::string& store_path, const std::string& id, int64_t frame_tokens,
                               int64_t embed, int64_t visual_dim, int64_t episodes_done = -1) {
  auto store = formats::EpisodeStore::open(store_path);
  if (episodes_done < 0) episodes_done = store->num_episodes();
  formats::create_group(store_path + "/features");
  formats::create_group(store_path + "/" + cache_path(id),
                        cache_header_attrs(*store, episodes_done, frame_tokens, embed, visual_dim));
}

// Writes features/<id>/<array>, shape (rows, row_shape...), from float32 values `x`, stored as float16
// when `f16`.
inline void write_cache_array(const std::string& store_path, const std::string& id, const std::string& array,
                              const std::vector<float>& x, int64_t rows, const std::vector<int64_t>& row_shape,
                              bool f16 = false) {
  formats::ArrayMeta meta;
  meta.shape = {rows};
  meta.chunks = {std::max<int64_t>(1, std::min<int64_t>(rows, 256))};
  for (auto s : row_shape) {
    meta.shape.push_back(s);
    meta.chunks.push_back(s);
  }
  meta.dtype = f16 ? formats::dtype_f16() : formats::dtype_f32();
  meta.compressor = formats::Compressor::zstd(1);
  auto a = formats::ZarrArray::create(store_path + "/" + cache_path(id, array), meta);
  if (f16) {
    std::vector<uint16_t> h(x.size());
    for (size_t i = 0; i < x.size(); ++i) h[i] = formats::float_to_half(x[i]);
    a.write_all(h.data(), false);
  } else {
    a.write_all(x.data(), false);
  }
}

using omla::test::expect_error;

}  // namespace omla::features::testing
