#include "formats/row_appender.h"

#include <algorithm>
#include <cstring>

#include "core/check.h"

namespace omla::formats {

RowAppender::RowAppender(ZarrArray array, int64_t committed_rows) : array_(std::move(array)) {
  const auto& m = array_.meta();
  OMLA_CHECK(m.ndim() >= 1, array_.dir(), "appendable arrays need a first (row) axis");
  for (int d = 1; d < m.ndim(); ++d)
    OMLA_CHECK(m.chunks[d] == std::max<int64_t>(1, m.shape[d]), array_.dir(), "appendable arrays must be chunked along the first axis only");
  OMLA_CHECK(m.shape[0] >= committed_rows, array_.dir(),
             "array has " << m.shape[0] << " rows but " << committed_rows << " are committed (truncated array?)");
  row_bytes_ = size_t(m.row_elements()) * size_t(m.dtype.size);
  chunk_rows_ = m.chunks[0];
  rows_ = committed_ = committed_rows;
  load_tail();
}

std::vector<int64_t> RowAppender::tail_index_vec() const {
  std::vector<int64_t> idx(array_.meta().ndim(), 0);
  idx[0] = tail_index_;
  return idx;
}

void RowAppender::load_tail() {
  tail_index_ = rows_ / chunk_rows_;
  tail_.assign(array_.meta().chunk_bytes(), 0);
  if (rows_ % chunk_rows_ != 0)
    array_.read_chunk(tail_index_vec(), tail_.data());
  else
    array_.meta().fill(tail_.data(), size_t(array_.meta().chunk_elements()));
  dirty_ = false;
}

void RowAppender::append(const void* rows, int64_t n) {
  const uint8_t* src = static_cast<const uint8_t*>(rows);
  while (n > 0) {
    int64_t offset = rows_ - tail_index_ * chunk_rows_;
    int64_t take = std::min(n, chunk_rows_ - offset);
    std::memcpy(tail_.data() + size_t(offset) * row_bytes_, src, size_t(take) * row_bytes_);
    rows_ += take;
    src += size_t(take) * row_bytes_;
    n -= take;
    dirty_ = true;
    if (offset + take == chunk_rows_) {
      array_.write_chunk(tail_index_vec(), tail_.data(), false);
      ++tail_index_;
      array_.meta().fill(tail_.data(), size_t(array_.meta().chunk_elements()));
      dirty_ = false;
    }
  }
}

void RowAppender::flush_chunks() {
  if (dirty_) array_.write_chunk(tail_index_vec(), tail_.data(), false);
  dirty_ = false;
}

void RowAppender::write_shape(bool sync) {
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
