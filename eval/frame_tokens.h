// The per-frame tokens of a store's feature cache as eval reads them. features/ loads the cache
// (features::load_feature_cache); eval needs only its numbers, so it does not depend on the cache's reader.
#pragma once

#include <cstdint>
#include <string>

#include "core/check.h"

namespace omla::eval {

struct FrameTokens {
  const float* data = nullptr;  // (steps, frame_tokens * embed) float32, one row per store step
  int64_t steps = 0;            // rows: the store's num_steps
  int64_t frame_tokens = 0;     // tokens per frame
  int64_t embed = 0;            // D
  std::string subject;          // the cache in errors: "features/<id>"
};

// The view of a loaded features::FeatureCache (or anything with its tokens, frame_tokens, embed and
// encoder_id), kept a template so that eval needs no features/ header; the cache must outlive the view.
template <typename Cache>
FrameTokens frame_tokens_of(const Cache& cache) {
  const int64_t row = cache.frame_tokens * cache.embed;
  return {cache.tokens.data(), row > 0 ? int64_t(cache.tokens.size()) / row : 0, cache.frame_tokens, cache.embed,
          "features/" + cache.encoder_id};
}

// Throws naming the cache unless it holds `steps` rows of (frame_tokens, embed) tokens: the store's and the policy's.
inline void check_frame_tokens(const FrameTokens& tokens, int64_t steps, int64_t frame_tokens, int64_t embed) {
  OMLA_CHECK(tokens.frame_tokens == frame_tokens && tokens.embed == embed, tokens.subject,
             "the cache's tokens are (" << tokens.frame_tokens << ", " << tokens.embed
                                        << ") per frame but the policy reads (" << frame_tokens << ", " << embed
                                        << ")");
  OMLA_CHECK(tokens.data != nullptr && tokens.steps == steps, tokens.subject,
             "the cache has " << tokens.steps << " rows of tokens but the store " << steps << " steps");
}

}  // namespace omla::eval
