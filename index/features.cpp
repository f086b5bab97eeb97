#include "index/features.h"

#include "core/check.h"
#include "core/thread_pool.h"
#include "features/cache_reader.h"
#include "formats/episode_store.h"

namespace omla::index {

void check_episode_ends(const std::vector<int64_t>& ends, int64_t n, const std::string& subject) {
  int64_t prev = 0;
  for (size_t e = 0; e < ends.size(); ++e) {
    OMLA_CHECK(ends[e] > prev, subject,
               "episode " << e << " is empty or out of order (ends " << prev << " then " << ends[e] << ")");
    prev = ends[e];
  }
  OMLA_CHECK(prev == n, subject, "episodes cover " << prev << " rows but the features have " << n);
}

FeatureMatrix load_features(const formats::EpisodeStore& store, const std::string& encoder, int threads) {
  auto cache = features::open_cache(store, encoder);
  FeatureMatrix m;
  m.n = store.num_steps();
  m.d = cache.visual_dim;
  m.source = store.path() + "/" + features::cache_path(cache.encoder_id, "f_ve");
  m.data = features::read_cache_rows(store, cache, "f_ve", 0, m.n, resolve_threads(threads));
  check_episode_ends(store.episode_ends(), m.n, store.path() + "/meta/episode_ends");
  return m;
}

}  // namespace omla::index
