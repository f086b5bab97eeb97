#include "ingest/zarr_ingest.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/check.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/sha256.h"
#include "core/version.h"
#include "formats/episode_store.h"
#include "formats/episode_writer.h"
#include "ingest/new_store_guard.h"

namespace fs = std::filesystem;

namespace omla::ingest {

std::string sha256_folder(const std::string& dir) {
  OMLA_CHECK(fs::is_directory(dir), dir, "not a folder");
  std::vector<std::string> files;
  for (auto& f : fs::recursive_directory_iterator(dir))
    if (f.is_regular_file()) files.push_back(fs::relative(f.path(), dir).generic_string());
  std::sort(files.begin(), files.end());
  Sha256 h;
  for (auto& rel : files) {
    // path, size and content hash of each file: a renamed or moved chunk changes the hash too
    std::string entry =
        rel + "\n" + std::to_string(file_size(dir + "/" + rel)) + "\n" + sha256_file(dir + "/" + rel) + "\n";
    h.update(entry);
  }
  return h.hex_digest();
}

namespace {

uint64_t folder_bytes(const std::string& dir) {
  uint64_t n = 0;
  for (auto& f : fs::recursive_directory_iterator(dir))
    if (f.is_regular_file()) n += f.file_size();
  return n;
}

}  // namespace

ZarrIngestReport ingest_zarr(const std::string& src, const std::string& out, const ZarrIngestOptions& o) {
  auto t0 = std::chrono::steady_clock::now();
  ZarrIngestReport report;
  report.source = src;
  OMLA_CHECK(path_exists(src), src, "source store not found");
  OMLA_CHECK(
      formats::is_foreign_store(src), src,
      "not a diffusion_policy replay buffer (a zarr group with data/<key> arrays and meta/episode_ends, without omla "
      "attributes)");
  OMLA_CHECK(fs::absolute(src).lexically_normal() != fs::absolute(out).lexically_normal(), "--out",
             "the output store is the source");
  const auto image_codec = formats::Compressor::parse(o.image_codec, "--image-codec");
  const auto lowdim_codec = formats::Compressor::parse(o.lowdim_codec, "--lowdim-codec");
  formats::ReaderOptions ro;
  ro.foreign = o.foreign;
  auto source = formats::EpisodeStore::open(src, ro);
  OMLA_CHECK(source->num_episodes() > 0, src + "/meta/episode_ends", "the source has no episodes");
  auto layout = formats::infer_foreign_layout(src, source->num_steps(), o.foreign);
  report.notes = layout.notes;
  report.task = layout.task;

  // the store's features: the inferred ones, in our codecs and chunking
  formats::StoreSpec spec;
  spec.fps = o.foreign.fps;
  for (auto f : source->spec().features) {
    const std::string& role = layout.roles.at(f.key);
    f.compressor = (role == "camera" || role == "depth") ? image_codec : lowdim_codec;
    f.chunk_steps = 0;
    spec.features.push_back(f);
  }
  OMLA_CHECK(!spec.features.empty(), src + "/data", "no array of the source is one row per step");

  std::unique_ptr<formats::EpisodeWriter> writer;
  NewStoreGuard guard(out, writer);
  if (path_exists(out + "/.zgroup")) writer = formats::EpisodeWriter::open(out);
  const std::string sha = sha256_folder(src);
  if (writer && writer->find_source(sha)) {
    report.skipped = true;
    const auto& prov = writer->sources()[size_t(*writer->find_source(sha))];
    report.task = writer->tasks()[size_t(prov.value("task", int64_t(0)))];
    return report;
  }
  if (!writer) {
    writer = formats::EpisodeWriter::open_or_create(out, spec);
  } else {
    for (auto& f : spec.features) {
      const auto* have = writer->spec().find(f.key);
      OMLA_CHECK(have && have->dtype == f.dtype && have->shape == f.shape, src,
                 "feature '" << f.key << "' (" << f.dtype.name() << ") is not in " << out
                             << " with this dtype and shape (map it with --map)");
    }
    OMLA_CHECK(
        writer->spec().features.size() == spec.features.size(), src,
        out << " has " << writer->spec().features.size() << " features, this source gives " << spec.features.size());
  }
  try {
    int64_t task = writer->add_task(layout.task);
    nlohmann::json arrays = nlohmann::json::object();
    for (auto& f : spec.features)
      arrays[f.key] = {{"source_array", layout.array_paths.at(f.key)},
                       {"role", layout.roles.at(f.key)},
                       {"dtype", f.dtype.name()},
                       {"shape", f.shape}};
    nlohmann::json map = nlohmann::json::object();
    for (auto& [array, role] : o.foreign.map) map[array] = role;
    nlohmann::json prov = {{"path", fs::absolute(src).lexically_normal().string()},
                           {"size", folder_bytes(src)},
                           {"sha256", sha},
                           {"converter", "omla ingest zarr"},
                           {"converter_version", omla::version()},
                           {"task", task},
                           {"layout", "diffusion_policy ReplayBuffer"},
                           {"map", map},
                           {"features", arrays},
                           {"inferred", layout.notes},
                           {"episodes", source->num_episodes()}};
    int64_t src_index = writer->add_source(prov);
    Progress progress(fs::path(src).filename().string(), source->num_episodes(), "episodes");
    std::vector<std::vector<uint8_t>> columns(spec.features.size());
    for (int64_t e = 0; e < source->num_episodes(); ++e) {
      const int64_t start = source->episode_start(e), steps = source->episode_length(e);
      formats::EpisodeData ep(steps);
      ep.task = task;
      ep.source = src_index;
      for (size_t c = 0; c < spec.features.size(); ++c) {
        const auto& reader = source->array(spec.features[c].key);
        columns[c].resize(size_t(steps) * reader.row_bytes());  // (steps, *shape)
        reader.read_rows(start, steps, columns[c].data(), 2);
        ep.set(spec.features[c].key, columns[c].data(), columns[c].size());
      }
      writer->append(ep);
      report.episodes++;
      report.steps += steps;
      progress.advance();
    }
    progress.finish();
    // feature descriptions: where each column came from and what it is
    auto zarr_meta = writer->metadata("zarr");
    if (!zarr_meta.is_object()) zarr_meta = nlohmann::json::object();
    zarr_meta["files"][sha] = {
        {"path", prov["path"]}, {"task", task}, {"instruction", layout.task}, {"features", arrays}};
    writer->set_metadata("zarr", zarr_meta);
    auto descriptions = writer->metadata("feature_descriptions");
    if (!descriptions.is_object()) descriptions = nlohmann::json::object();
    for (auto& f : spec.features)
      if (!descriptions.contains(f.key))
        descriptions[f.key] =
            layout.roles.at(f.key) + " from " + layout.array_paths.at(f.key) + " of a diffusion_policy replay buffer";
    writer->set_metadata("feature_descriptions", descriptions);
    // diffusion_policy records images upright (OpenCV row order)
    if (writer->metadata("images").is_null())
      writer->set_metadata("images",
                           {{"convention", "upright"}, {"flipped_on_ingest", false}, {"interpolation", "none"}});
    writer->commit();
  } catch (...) {
    writer->rollback();
    throw;
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace omla::ingest
