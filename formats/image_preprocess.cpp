#include "formats/image_preprocess.h"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/check.h"

namespace omla::formats {

namespace {

template <typename T>
void preprocess(const T* src, int h, int w, int c, T* dst, int oh, int ow, bool flip) {
  OMLA_CHECK(h > 0 && w > 0 && oh > 0 && ow > 0 && c >= 1 && c <= 4, "image",
             "cannot resize a " << h << "x" << w << "x" << c << " frame to " << oh << "x" << ow);
  const int type = CV_MAKETYPE(cv::DataType<T>::depth, c);
  cv::Mat in(h, w, type, const_cast<T*>(src));
  cv::Mat out(oh, ow, type, dst);
  // resize first, then flip: the order the stores were made with (area resizing is not flip-symmetric)
  if (oh == h && ow == w) {
    if (flip) cv::flip(in, out, 0);
    else in.copyTo(out);
  } else if (flip) {
    cv::Mat tmp;
    cv::resize(in, tmp, cv::Size(ow, oh), 0, 0, cv::INTER_AREA);
    cv::flip(tmp, out, 0);
  } else {
    cv::resize(in, out, cv::Size(ow, oh), 0, 0, cv::INTER_AREA);
  }
}

}  // namespace

void preprocess_frame(const uint8_t* src, int height, int width, int channels, uint8_t* dst, int out_height,
                      int out_width, bool flip_vertical) {
  preprocess(src, height, width, channels, dst, out_height, out_width, flip_vertical);
}

void preprocess_frame(const float* src, int height, int width, int channels, float* dst, int out_height, int out_width,
                      bool flip_vertical) {
  preprocess(src, height, width, channels, dst, out_height, out_width, flip_vertical);
}

}  // namespace omla::formats
