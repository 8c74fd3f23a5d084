// Images: owning `Image<T>` (rows packed, stride == width) and non-owning `ImageView<T>` (any
// stride). Depth comes as raw 16-bit units with a scale (`DepthImage`), or as float metres
// (`Image<float>`).
#pragma once

#include <algorithm>
#include <cassert>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "telemesh/core/expected.hpp"

namespace telemesh {

// 8-bit RGB pixel (no padding: 3 bytes, so an Image<Rgb8> is a packed RGB buffer).
struct Rgb8 {
  std::uint8_t r = 0, g = 0, b = 0;
  friend bool operator==(const Rgb8&, const Rgb8&) = default;
};
static_assert(sizeof(Rgb8) == 3);

// Largest image any reader may allocate: 2^28 pixels (16384 x 16384). Headers asking for more are
// refused.
inline constexpr std::int64_t kMaxImagePixels = std::int64_t{1} << 28;

// A rectangle of pixels in memory that someone else owns. `stride` is in elements (>= width).
// Thread-safety: a view is a pointer; concurrent reads are fine, writes follow the owner's rules.
template <typename T>
class ImageView {
 public:
  ImageView() = default;
  // Preconditions: width, height >= 0; stride >= width; data spans (height-1)*stride + width
  // elements.
  ImageView(T* data, int width, int height, std::ptrdiff_t stride)
      : data_(data), width_(width), height_(height), stride_(stride) {
    assert(width >= 0 && height >= 0 && stride >= width);
  }
  ImageView(T* data, int width, int height) : ImageView(data, width, height, width) {}
  // A view of const pixels from a view of mutable ones.
  template <typename U>
  requires std::is_same_v<const U, T> ImageView(
      ImageView<U> other)  // NOLINT: implicit like T* -> const T*
      : ImageView(other.data(), other.width(), other.height(), other.stride()) {}

  int width() const { return width_; }
  int height() const { return height_; }
  std::ptrdiff_t stride() const { return stride_; }
  bool empty() const { return width_ == 0 || height_ == 0; }
  T* data() const { return data_; }
  bool Contains(int x, int y) const { return x >= 0 && y >= 0 && x < width_ && y < height_; }

  // Precondition: Contains(x, y).
  T& operator()(int x, int y) const {
    assert(Contains(x, y));
    return data_[static_cast<std::ptrdiff_t>(y) * stride_ + x];
  }
  // Precondition: 0 <= y < height.
  std::span<T> Row(int y) const {
    assert(y >= 0 && y < height_);
    return {data_ + static_cast<std::ptrdiff_t>(y) * stride_, static_cast<std::size_t>(width_)};
  }
  // The w x h rectangle at (x, y), sharing these pixels. Precondition: it lies inside this view.
  ImageView Sub(int x, int y, int w, int h) const {
    assert(x >= 0 && y >= 0 && w >= 0 && h >= 0 && x + w <= width_ && y + h <= height_);
    return {data_ + static_cast<std::ptrdiff_t>(y) * stride_ + x, w, h, stride_};
  }

 private:
  T* data_ = nullptr;
  int width_ = 0;
  int height_ = 0;
  std::ptrdiff_t stride_ = 0;
};

// An image that owns its pixels, rows packed. Copyable and movable like a std::vector.
template <typename T>
class Image {
 public:
  Image() = default;
  // Precondition: 0 <= width * height <= kMaxImagePixels (use Allocate for sizes from untrusted
  // input).
  Image(int width, int height, T fill = T{})
      : pixels_(static_cast<std::size_t>(width) * static_cast<std::size_t>(height), fill),
        width_(width),
        height_(height) {
    assert(width >= 0 && height >= 0);
  }
  // Checked construction for sizes read from files or the network: kOutOfRange beyond
  // kMaxImagePixels.
  static Expected<Image> Allocate(std::int64_t width, std::int64_t height, T fill = T{});

  // Resizes to width x height, reusing the allocation when it is big enough; contents are
  // unspecified.
  void Resize(int width, int height) {
    pixels_.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
    width_ = width;
    height_ = height;
  }
  void Fill(T value) { std::fill(pixels_.begin(), pixels_.end(), value); }

  int width() const { return width_; }
  int height() const { return height_; }
  std::ptrdiff_t stride() const { return width_; }
  bool empty() const { return pixels_.empty(); }
  std::size_t size() const { return pixels_.size(); }
  T* data() { return pixels_.data(); }
  const T* data() const { return pixels_.data(); }
  std::span<T> pixels() { return pixels_; }
  std::span<const T> pixels() const { return pixels_; }
  bool Contains(int x, int y) const { return x >= 0 && y >= 0 && x < width_ && y < height_; }

  T& operator()(int x, int y) {
    assert(Contains(x, y));
    return pixels_[static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) +
                   static_cast<std::size_t>(x)];
  }
  const T& operator()(int x, int y) const {
    assert(Contains(x, y));
    return pixels_[static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) +
                   static_cast<std::size_t>(x)];
  }

  std::span<T> Row(int y) { return view().Row(y); }
  std::span<const T> Row(int y) const { return view().Row(y); }

  ImageView<T> view() { return {pixels_.data(), width_, height_}; }
  ImageView<const T> view() const { return {pixels_.data(), width_, height_}; }

  friend bool operator==(const Image& a, const Image& b) {
    return a.width_ == b.width_ && a.height_ == b.height_ && a.pixels_ == b.pixels_;
  }

 private:
  std::vector<T> pixels_;
  int width_ = 0;
  int height_ = 0;
};

template <typename T>
Expected<Image<T>> Image<T>::Allocate(std::int64_t width, std::int64_t height, T fill) {
  if (width < 0 || height < 0 || (width > 0 && height > kMaxImagePixels / width)) {
    return MakeError(ErrorCode::kOutOfRange, "image of " + std::to_string(width) + " x " +
                                                 std::to_string(height) +
                                                 " pixels exceeds the limit of 2^28 pixels");
  }
  return Image<T>(static_cast<int>(width), static_cast<int>(height), fill);
}

using ColorImage = Image<Rgb8>;

// Bilinear sample of a colour image at (x, y), pixel centres at integers, clamped to the border, as
// floats 0..255. Precondition: the image is not empty.
Eigen::Vector3f SampleBilinear(const ColorImage& image, float x, float y);
using MaskImage = Image<std::uint8_t>;  // 0 = background, anything else = foreground
// Body index as the Kinect SDK gives it: 0-5 = the person seen there, kBodyIndexNone = background.
using BodyIndexImage = Image<std::uint8_t>;
inline constexpr std::uint8_t kBodyIndexNone = 255;
using DepthImageM = Image<float>;  // metres along the optical axis; 0 = no measurement

// Raw sensor depth: 16-bit units along the optical axis, `units_per_m` of them per metre (1000 for
// millimetres, 5000 for ICL-NUIM/TUM). 0 means no measurement.
struct DepthImage {
  Image<std::uint16_t> raw;
  float units_per_m = 1000.0f;

  int width() const { return raw.width(); }
  int height() const { return raw.height(); }
  float MetresAt(int x, int y) const { return static_cast<float>(raw(x, y)) / units_per_m; }
  // Converts every pixel to metres into `out` (resized, allocation reused).
  void ToMetres(DepthImageM& out) const;
};

}  // namespace telemesh
