#include "features/cache_writer.h"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <filesystem>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/sha256.h"
#include "core/thread_pool.h"
#include "core/version.h"
#include "formats/row_appender.h"
#include "formats/zarr_group.h"
#include "model/policy.h"

namespace omla::features {

namespace fs = std::filesystem;
using formats::ArrayMeta;
using formats::Compressor;
using formats::EpisodeStore;
using formats::RowAppender;
using formats::ZarrArray;

namespace {

ZarrArray create_rows_array(const std::string& dir, std::vector<int64_t> row_shape, formats::DType dtype) {
  ArrayMeta m;
  m.shape = {0};
  int64_t row_bytes = dtype.size;
  for (auto s : row_shape) row_bytes *= s;
  m.chunks = {std::clamp<int64_t>((256 << 10) / std::max<int64_t>(1, row_bytes), 1, 8192)};
  for (auto s : row_shape) {
    m.shape.push_back(s);
    m.chunks.push_back(s);
  }
  m.dtype = dtype;
  m.compressor = Compressor::zstd(1);
  return ZarrArray::create(dir, m);
}

}  // namespace

nlohmann::json FeatureCacheOptions::to_json() const {
  return {{"checkpoint", checkpoint},     {"cameras", cameras}, {"proprio", proprio}, {"text_encoder", text.to_json()},
          {"tokens_dtype", tokens_dtype}, {"batch", batch},     {"threads", threads}, {"device", device}};
}

std::string encoder_id(const std::string& checkpoint_checksum, const nlohmann::json& preprocessing) {
  return sha256_hex(checkpoint_checksum + "\n" + preprocessing.dump()).substr(0, 16);
}

FeatureCacheReport cache_features(const std::string& store_path, const FeatureCacheOptions& o) {
  auto t_start = std::chrono::steady_clock::now();
  OMLA_CHECK(!o.checkpoint.empty(), "--base", "a base checkpoint is needed to compute features");
  OMLA_CHECK(o.batch > 0, "--batch", "batch must be positive");
  OMLA_CHECK(o.tokens_dtype == "float16" || o.tokens_dtype == "float32", "--dtype",
             "tokens are stored as float16 or float32");
  auto store = EpisodeStore::open(store_path);
  OMLA_CHECK(!store->foreign(), store_path,
             "a store written by others (diffusion_policy layout) is read-only here: convert it with omla ingest zarr "
                 << store_path << " --out STORE, then cache STORE's features");
  torch::Device device = model::parse_device(o.device);
  if (o.threads > 0) torch::set_num_threads(o.threads);
  auto policy = model::Policy::load(o.checkpoint, device);
  policy.eval();
  const auto& cfg = policy.config();

  // inputs must be what the encoder expects
  OMLA_CHECK(int(o.cameras.size()) == cfg.cameras, "--cameras",
             "the policy reads " << cfg.cameras << " cameras but " << o.cameras.size() << " are given");
  for (auto& cam : o.cameras) {
    const auto* f = store->spec().find(cam);
    OMLA_CHECK(f != nullptr, store_path, "the store has no camera column '" << cam << "'");
    OMLA_CHECK(f->dtype == formats::dtype_u8() && f->shape.size() == 3 && f->shape[2] == 3, cam,
               "a camera column must be uint8 (H, W, 3)");
    OMLA_CHECK(f->shape[0] == cfg.image_size && f->shape[1] == cfg.image_size, cam,
               "images are " << f->shape[0] << "x" << f->shape[1] << " but the encoder expects " << cfg.image_size
                             << "x" << cfg.image_size << " (re-ingest with --image-size " << cfg.image_size << ")");
  }
  // the base's own columns unless the store names them otherwise
  const std::vector<std::string> proprio_keys = o.proprio.empty() ? cfg.proprio_keys : o.proprio;
  const int64_t proprio_dim = formats::proprio_width(*store, proprio_keys);
  OMLA_CHECK(
      proprio_dim == cfg.proprio_dim, "--proprio",
      "the proprio columns give " << proprio_dim << " values per step but the policy expects " << cfg.proprio_dim);
  model::TextEncoderOptions text = o.text;
  text.dim = cfg.text_dim;
  model::TaskEmbeddings embeddings(model::make_text_encoder(text));

  nlohmann::json preprocessing = {
      {"cameras", o.cameras},
      {"proprio", proprio_keys},
      {"image_size", cfg.image_size},
      {"image_convention",
       store->attrs().value("metadata", nlohmann::json::object()).value("images", nlohmann::json())},
      {"text_encoder", text.to_json()},
      {"tokens_dtype", o.tokens_dtype}};
  FeatureCacheReport report;
  report.encoder_id = encoder_id(policy.checksum(), preprocessing);
  report.group = cache_path(report.encoder_id);
  const std::string group = store_path + "/" + report.group;
  for (auto& other : list_caches(*store))
    if (other != report.encoder_id)
      report.notes.push_back("another encoder's cache is present and left alone: " + cache_path(other));

  // one run at a time writes a cache (a second would interleave its rows): the lock sits beside it
  formats::create_group(store_path + "/features");
  FileLock lock(store_path + "/features/." + report.encoder_id + ".lock",
                "another `omla features` run is writing this cache; wait for it to finish", group);
  // an existing cache of this encoder is resumed, unless the store's episodes changed under it
  int64_t done = 0;
  if (formats::is_group(group)) {
    auto had = read_cache_header(*store, report.encoder_id);
    if (cache_prefix_matches(*store, had)) {
      done = had.episodes_done;
    } else {
      report.notes.push_back("stale cache " + report.group +
                             " (the store's episodes changed since it was made): rebuilt");
      fs::remove_all(group);
    }
  }
  const int64_t T_tok = cfg.frame_tokens(), D = cfg.embed, F = cfg.visual_dim();
  auto tokens_dtype = o.tokens_dtype == "float16" ? formats::dtype_f16() : formats::dtype_f32();
  if (!formats::is_group(group)) {
    formats::create_group(store_path + "/features");
    formats::create_group(group);
    create_rows_array(group + "/tokens", {T_tok, D}, tokens_dtype);
    create_rows_array(group + "/f_ve", {F}, formats::dtype_f32());
    done = 0;
  }
  const int64_t rows_done = done ? store->episode_ends()[size_t(done - 1)] : 0;
  RowAppender tokens_out(ZarrArray::open(group + "/tokens"), rows_done);
  RowAppender fve_out(ZarrArray::open(group + "/f_ve"), rows_done);
  OMLA_CHECK(tokens_out.row_bytes() == size_t(T_tok * D * tokens_dtype.size) && fve_out.row_bytes() == size_t(F * 4),
             group, "the cache's arrays have another size than this encoder's output");
  report.episodes_reused = done;

  auto write_attrs = [&](int64_t episodes_done) {
    auto a = cache_header_attrs(*store, episodes_done, T_tok, D, F);
    a.update({{"encoder_id", report.encoder_id},
              {"checkpoint", o.checkpoint},
              {"checkpoint_checksum", policy.checksum()},
              {"policy_config", cfg.to_json()},
              {"preprocessing", preprocessing},
              {"settings", o.to_json()},
              {"omla_version", std::string(version()) + " (" + git_version() + ")"}});
    formats::write_attrs(group, a, true);
  };
  if (done == 0) write_attrs(0);

  const int64_t total_frames = store->num_steps() - rows_done;
  Progress progress("features", total_frames, "frames");
  torch::NoGradGuard no_grad;
  const int H = cfg.image_size;
  std::vector<std::vector<uint8_t>> images(o.cameras.size());
  std::vector<float> proprio;
  std::vector<float> row_buffer;
  for (int64_t e = done; e < store->num_episodes(); ++e) {
    const int64_t start = store->episode_start(e), T = store->episode_length(e);
    torch::Tensor task = embeddings.get(store->tasks()[size_t(store->episode_task(e))]);
    for (int64_t b0 = 0; b0 < T; b0 += o.batch) {
      const int64_t n = std::min<int64_t>(o.batch, T - b0);
      std::vector<torch::Tensor> cams;
      for (size_t c = 0; c < o.cameras.size(); ++c) {
        images[c].resize(size_t(n * H * H * 3));
        store->array(o.cameras[c]).read_rows(start + b0, n, images[c].data());
        cams.push_back(torch::from_blob(images[c].data(), {n, H, H, 3}, torch::kUInt8));
      }
      proprio.assign(size_t(n * proprio_dim), 0.f);
      int64_t offset = 0;
      for (auto& key : proprio_keys) {
        const auto& a = store->array(key);
        int64_t d = a.meta().row_elements();
        row_buffer.resize(size_t(n * d));
        a.read_rows(start + b0, n, row_buffer.data());
        for (int64_t i = 0; i < n; ++i)
          std::copy_n(row_buffer.data() + i * d, d, proprio.data() + i * proprio_dim + offset);
        offset += d;
      }
      auto out = policy.encode_frames(cams, torch::from_blob(proprio.data(), {n, proprio_dim}, torch::kFloat32), task);
      auto tok = out.tokens.to(torch::kCPU, torch::kFloat32).contiguous();
      auto vis = out.visual.to(torch::kCPU, torch::kFloat32).contiguous();
      OMLA_CHECK(tok.sizes() == torch::IntArrayRef({n, T_tok, D}) && vis.sizes() == torch::IntArrayRef({n, F}),
                 o.checkpoint,
                 "the encoder returned tokens " << tok.sizes() << " and f_ve " << vis.sizes() << ", expected (" << n
                                                << ", " << T_tok << ", " << D << ") and (" << n << ", " << F << ")");
      OMLA_CHECK(torch::isfinite(tok).all().item<bool>() && torch::isfinite(vis).all().item<bool>(), group,
                 "the encoder produced NaN or infinite features for episode "
                     << e << " steps " << b0 << ".." << b0 + n - 1 << " (a broken checkpoint?)");
      if (o.tokens_dtype == "float16") {
        auto half = tok.to(torch::kFloat16).contiguous();
        tokens_out.append(half.data_ptr(), n);
      } else {
        tokens_out.append(tok.data_ptr(), n);
      }
      fve_out.append(vis.data_ptr(), n);
      report.frames += n;
      progress.advance(n);
    }
    report.episodes_cached++;
    // commit point: the group attributes name the episodes whose rows are complete
    if ((e + 1 - done) % o.commit_every == 0 || e + 1 == store->num_episodes()) {
      tokens_out.publish(false);
      fve_out.publish(false);
      sync_filesystem(group);
      tokens_out.mark_committed();
      fve_out.mark_committed();
      write_attrs(e + 1);
    }
  }
  progress.finish();
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return report;
}

}  // namespace omla::features
