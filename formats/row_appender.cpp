#include "formats/row_appender.h"

#include <algorithm>
#include <cstring>

#include "core/check.h"

namespace omla::formats {

RowAppender::RowAppender(ZarrArray array, int64_t committed_rows) : array_(std::move(array)) {
  const auto& m = array_.meta();
  OMLA_CHECK(m.ndim() >= 1, array_.dir(), "appendable arrays need a first (row) axis");
  for (int d = 1; d < m.ndim(); ++d)
    OMLA_CHECK(m.chunks[d] == std::max<int64_t>(1, m.shape[d]), array_.dir(),
               "appendable arrays must be chunked along the first axis only");
  OMLA_CHECK(m.shape[0] >= committed_rows, array_.dir(),
             "array has " << m.shape[0] << " rows but " << committed_rows << " are committed (truncated array?)");
  row_bytes_ = size_t(m.row_elements()) * size_t(m.dtype.size);
  chunk_rows_ = m.chunks[0];
  rows_ = committed_ = committed_rows;
  const ChunkManifest* have = array_.manifest();
  manifest_ = committed_rows == 0 || (have && have->chunk_rows == chunk_rows_ && have->rows >= committed_rows);
  if (have) manifest_rows_ = have->rows;
  if (manifest_ && have) {
    // chunks complete at the commit never change; the partly filled one is rewritten at the next publish
    records_.assign(have->chunks.begin(), have->chunks.begin() + std::min<int64_t>(int64_t(have->chunks.size()),
                                                                                   committed_rows / chunk_rows_));
  }
  load_tail();
}

std::vector<int64_t> RowAppender::chunk_index_vec(int64_t chunk) const {
  std::vector<int64_t> idx(array_.meta().ndim(), 0);
  idx[0] = chunk;
  return idx;
}

void RowAppender::load_tail() {
  tail_index_ = rows_ / chunk_rows_;
  tail_.assign(array_.meta().chunk_bytes(), 0);
  if (rows_ % chunk_rows_ != 0) array_.read_chunk(chunk_index_vec(tail_index_), tail_.data());
  else array_.meta().fill(tail_.data(), size_t(array_.meta().chunk_elements()));
  // a partly filled chunk is written again at the next publish, so its record is that write's
  dirty_ = rows_ % chunk_rows_ != 0;
  if (manifest_) records_.resize(size_t(tail_index_));
  pending_ = nullptr;
  pending_chunks_ = pending_rest_ = 0;
}

void RowAppender::write_tail() {
  // rows past the end of a partly filled chunk read as the fill value (the tail is not refilled per chunk)
  const int64_t filled = rows_ - tail_index_ * chunk_rows_;
  if (filled < chunk_rows_)
    array_.meta().fill(tail_.data() + size_t(filled) * row_bytes_,
                       size_t(chunk_rows_ - filled) * size_t(array_.meta().row_elements()));
  write_chunk_at_tail(tail_.data());
}

void RowAppender::write_chunk_at_tail(const void* chunk) {
  ChunkRecord r = array_.write_chunk(chunk_index_vec(tail_index_), chunk, false);
  if (!manifest_) return;
  if (records_.size() <= size_t(tail_index_)) records_.resize(size_t(tail_index_) + 1);
  records_[size_t(tail_index_)] = r;
}

void RowAppender::append(const void* rows, int64_t n) {
  const int64_t whole = begin_append(rows, n);
  for (int64_t i = 0; i < whole; ++i) write_whole_chunk(i);
  end_append();
}

int64_t RowAppender::begin_append(const void* rows, int64_t n) {
  OMLA_CHECK(pending_ == nullptr, array_.dir(), "internal: begin_append before the last end_append");
  const uint8_t* src = static_cast<const uint8_t*>(rows);
  const int64_t offset = rows_ - tail_index_ * chunk_rows_;
  if (offset > 0 && n > 0) {
    const int64_t take = std::min(n, chunk_rows_ - offset);
    std::memcpy(tail_.data() + size_t(offset) * row_bytes_, src, size_t(take) * row_bytes_);
    rows_ += take;
    src += size_t(take) * row_bytes_;
    n -= take;
    dirty_ = true;
    if (offset + take == chunk_rows_) {
      write_tail();
      ++tail_index_;
      dirty_ = false;
    }
  }
  // the tail is empty now unless every row went into it (n = 0)
  pending_ = src;
  pending_chunks_ = n / chunk_rows_;
  pending_rest_ = n % chunk_rows_;
  // each whole chunk's record has its own place before the threads write them
  if (manifest_ && records_.size() < size_t(tail_index_ + pending_chunks_))
    records_.resize(size_t(tail_index_ + pending_chunks_));
  return pending_chunks_;
}

void RowAppender::write_whole_chunk(int64_t i) {
  OMLA_CHECK(pending_ != nullptr && i >= 0 && i < pending_chunks_, array_.dir(),
             "internal: whole chunk " << i << " of " << pending_chunks_ << " outside begin_append/end_append");
  // a whole chunk of input is encoded from where it lies, without a copy into the tail
  const int64_t chunk = tail_index_ + i;
  ChunkRecord r = array_.write_chunk(chunk_index_vec(chunk), pending_ + size_t(i * chunk_rows_) * row_bytes_, false);
  if (manifest_) records_[size_t(chunk)] = r;
}

void RowAppender::end_append() {
  OMLA_CHECK(pending_ != nullptr, array_.dir(), "internal: end_append without begin_append");
  tail_index_ += pending_chunks_;
  rows_ += pending_chunks_ * chunk_rows_;
  if (pending_chunks_ > 0) dirty_ = false;
  if (pending_rest_ > 0) {
    std::memcpy(tail_.data(), pending_ + size_t(pending_chunks_ * chunk_rows_) * row_bytes_,
                size_t(pending_rest_) * row_bytes_);
    rows_ += pending_rest_;
    dirty_ = true;
  }
  pending_ = nullptr;
  pending_chunks_ = pending_rest_ = 0;
}

void RowAppender::flush_chunks() {
  if (dirty_) write_tail();
  dirty_ = false;
}

bool RowAppender::published() const {
  // an empty array needs no manifest until its first publish
  return array_.meta().shape[0] == rows_ &&
         (!manifest_ || manifest_rows_ == rows_ || (rows_ == 0 && manifest_rows_ < 0));
}

void RowAppender::write_shape(bool sync) {
  if (manifest_ && manifest_rows_ != rows_) {
    flush_chunks();  // the manifest describes the chunk files as they are
    ChunkManifest m;
    m.rows = rows_;
    m.chunk_rows = chunk_rows_;
    m.chunks.assign(records_.begin(), records_.begin() + (rows_ + chunk_rows_ - 1) / chunk_rows_);
    if (m.tail_rows() > 0) m.tail_crc = crc32_of(tail_.data(), size_t(m.tail_rows()) * row_bytes_);
    m.write(array_.dir(), sync);
    manifest_rows_ = rows_;
  }
  auto shape = array_.meta().shape;
  if (shape[0] == rows_) return;
  shape[0] = rows_;
  array_.set_shape(shape, sync);
}

void RowAppender::rollback() {
  rows_ = committed_;
  load_tail();
}

}  // namespace omla::formats
