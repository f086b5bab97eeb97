// An array that grows along its first axis: rows are buffered in the chunk they fall in and written
// chunk by chunk; the .zarray shape (what readers see) changes only at publish.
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
  // Writes the partly filled last chunk (no fsync).
  void flush_chunks();
  // Sets the .zarray shape to rows() (fsync when `sync`); call after flush_chunks.
  void write_shape(bool sync);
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
  std::vector<int64_t> tail_index_vec() const;

  ZarrArray array_;
  size_t row_bytes_ = 0;       // bytes per first-axis row
  int64_t chunk_rows_ = 1;     // rows per chunk
  int64_t rows_ = 0;
  int64_t committed_ = 0;
  int64_t tail_index_ = 0;     // chunk holding row rows_
  std::vector<uint8_t> tail_;  // (chunk_rows, row) contents of chunk tail_index_
  bool dirty_ = false;
};

}  // namespace omla::formats
