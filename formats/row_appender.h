// An array that grows along its first axis: rows are buffered in the chunk they fall in and written
// chunk by chunk; the .zarray shape (what readers see) and the chunk manifest change only at publish.
#pragma once

#include <cstdint>
#include <vector>

#include "formats/zarr_array.h"

namespace omla::formats {

// Used by the episode writer and by the stages that add per-row arrays (the feature cache).
class RowAppender {
 public:
  // Opens `array` (chunked along the first axis only) to append after its first `committed_rows` rows;
  // rows beyond them, left by an interrupted writer, are overwritten.
  RowAppender(ZarrArray array, int64_t committed_rows);

  const ZarrArray& array() const { return array_; }
  size_t row_bytes() const { return row_bytes_; }
  int64_t rows() const { return rows_; }            // committed + pending
  int64_t committed() const { return committed_; }  // rows at the last publish

  // Appends n rows (n * row_bytes() bytes); full chunks are written as they fill (no fsync).
  void append(const void* rows, int64_t n);
  // append() in three steps, so that a caller can encode the whole chunks of several arrays on all cores:
  // begin_append fills the partly filled chunk (writing it when it fills) and returns how many whole chunks
  // of the rest it will write from where they lie (the rows must stay valid until end_append);
  // write_whole_chunk(i), i < that count, writes the i-th (thread-safe for distinct i); end_append keeps the
  // rows left over as the new partly filled chunk.
  int64_t begin_append(const void* rows, int64_t n);
  void write_whole_chunk(int64_t i);
  void end_append();
  // Writes the partly filled last chunk (no fsync).
  void flush_chunks();
  // Writes the chunk manifest of rows() (flushing the last chunk first) and sets the .zarray shape to it
  // (fsync when `sync`). Also repairs what an interrupted writer left beyond the committed rows.
  void write_shape(bool sync);
  // Whether the .zarray shape and the chunk manifest both say rows() (nothing to repair).
  bool published() const;
  // flush_chunks + write_shape: the pending rows are visible to readers after this.
  void publish(bool sync) {
    flush_chunks();
    write_shape(sync);
  }
  void mark_committed() { committed_ = rows_; }
  // Forgets rows appended since the last mark_committed.
  void rollback();

 private:
  void load_tail();
  void write_tail();
  // Encodes and writes `chunk` (chunk_bytes) as chunk tail_index_ and records it in the manifest.
  void write_chunk_at_tail(const void* chunk);
  std::vector<int64_t> chunk_index_vec(int64_t chunk) const;

  ZarrArray array_;
  size_t row_bytes_ = 0;    // bytes per first-axis row
  int64_t chunk_rows_ = 1;  // rows per chunk
  int64_t rows_ = 0;
  // begin_append's whole chunks, written by write_whole_chunk: where they lie, how many, rows left over
  const uint8_t* pending_ = nullptr;
  int64_t pending_chunks_ = 0, pending_rest_ = 0;
  int64_t committed_ = 0;
  int64_t tail_index_ = 0;     // chunk holding row rows_
  std::vector<uint8_t> tail_;  // (chunk_rows, row) contents of chunk tail_index_
  bool dirty_ = false;
  // what each chunk file holds, for the manifest: (ceil(rows / chunk_rows),); kept only when the array
  // has a manifest or starts empty (an older store's arrays go on without one)
  bool manifest_ = false;
  int64_t manifest_rows_ = -1;  // rows of the manifest on disk (-1: none)
  std::vector<ChunkRecord> records_;
};

}  // namespace omla::formats
