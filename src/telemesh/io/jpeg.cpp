// JPEG through libjpeg-turbo's TurboJPEG API, which reports errors as return codes (no longjmp).
#include <turbojpeg.h>

#include <fmt/format.h>

#include "telemesh/io/image_codec.hpp"

namespace telemesh::io {
namespace {

struct TjHandle {
  tjhandle h;
  explicit TjHandle(tjhandle handle) : h(handle) {}
  ~TjHandle() {
    if (h) tjDestroy(h);
  }
  TjHandle(const TjHandle&) = delete;
  TjHandle& operator=(const TjHandle&) = delete;
};

// Checks the SOI marker and reads the header's size with `tj`.
Status ReadHeader(const TjHandle& tj, std::span<const std::uint8_t> bytes, int& width,
                  int& height) {
  if (bytes.size() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8) {
    return MakeError(ErrorCode::kCorrupt, "not a JPEG file (no SOI marker)");
  }
  if (bytes.size() > 0xFFFF'FFFFu) return MakeError(ErrorCode::kOutOfRange, "JPEG over 4 GiB");
  if (!tj.h) return MakeError(ErrorCode::kInternal, "TurboJPEG could not start");
  int subsamp = 0, colorspace = 0;
  if (tjDecompressHeader3(tj.h, bytes.data(), static_cast<unsigned long>(bytes.size()), &width,
                          &height, &subsamp, &colorspace) != 0) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("bad JPEG header: {}", tjGetErrorStr2(tj.h)));
  }
  return {};
}

// Decodes into `out`, whose size is the header's.
Status Decompress(const TjHandle& tj, std::span<const std::uint8_t> bytes, ImageView<Rgb8> out) {
  if (tjDecompress2(tj.h, bytes.data(), static_cast<unsigned long>(bytes.size()),
                    reinterpret_cast<unsigned char*>(out.data()), out.width(),
                    static_cast<int>(out.stride() * 3), out.height(), TJPF_RGB,
                    TJFLAG_ACCURATEDCT) != 0) {
    // Warnings (e.g. a few bytes of trailing garbage) still decode; errors do not.
    if (tjGetErrorCode(tj.h) == TJERR_FATAL) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("bad JPEG data: {}", tjGetErrorStr2(tj.h)));
    }
  }
  return {};
}

}  // namespace

Status DecodeJpegInto(std::span<const std::uint8_t> bytes, ColorImage& image) {
  TjHandle tj(tjInitDecompress());
  int width = 0, height = 0;
  TELEMESH_RETURN_IF_ERROR(ReadHeader(tj, bytes, width, height));
  if (width <= 0 || height <= 0 || static_cast<std::int64_t>(width) * height > kMaxImagePixels) {
    return MakeError(
        ErrorCode::kOutOfRange,
        fmt::format("JPEG of {} x {} pixels exceeds the limit of 2^28 pixels", width, height));
  }
  image.Resize(width, height);  // keeps the allocation when it is big enough (per-frame reuse)
  return Decompress(tj, bytes, image.view());
}

Status DecodeJpegInto(std::span<const std::uint8_t> bytes, ImageView<Rgb8> out) {
  TjHandle tj(tjInitDecompress());
  int width = 0, height = 0;
  TELEMESH_RETURN_IF_ERROR(ReadHeader(tj, bytes, width, height));
  if (width != out.width() || height != out.height()) {
    return MakeError(ErrorCode::kOutOfRange,
                     fmt::format("JPEG of {} x {} pixels does not fill the {} x {} pixels given",
                                 width, height, out.width(), out.height()));
  }
  if (out.empty()) return {};
  return Decompress(tj, bytes, out);
}

JpegEncoder::~JpegEncoder() {
  if (buffer_) tjFree(buffer_);
  if (handle_) tjDestroy(static_cast<tjhandle>(handle_));
}

Expected<std::span<const std::uint8_t>> JpegEncoder::Encode(ImageView<const Rgb8> image,
                                                            int quality) {
  if (image.empty())
    return MakeError(ErrorCode::kInvalidArgument, "cannot encode an empty image as JPEG");
  if (quality < 1 || quality > 100) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("JPEG quality {} is not in 1-100", quality));
  }
  if (!handle_) handle_ = tjInitCompress();
  if (!handle_) return MakeError(ErrorCode::kInternal, "TurboJPEG could not start");
  // The worst case for this size, so TurboJPEG never reallocates (TJFLAG_NOREALLOC).
  const unsigned long need = tjBufSize(image.width(), image.height(), TJSAMP_420);
  if (need > capacity_) {
    if (buffer_) tjFree(buffer_);
    buffer_ = tjAlloc(static_cast<int>(need));
    capacity_ = buffer_ ? need : 0;
    if (!buffer_) return MakeError(ErrorCode::kInternal, "JPEG buffer allocation failed");
  }
  unsigned long size = capacity_;
  const auto tj = static_cast<tjhandle>(handle_);
  if (tjCompress2(tj, reinterpret_cast<const unsigned char*>(image.data()), image.width(),
                  static_cast<int>(image.stride() * 3), image.height(), TJPF_RGB, &buffer_, &size,
                  TJSAMP_420, quality, TJFLAG_FASTDCT | TJFLAG_NOREALLOC) != 0) {
    return MakeError(ErrorCode::kInternal,
                     fmt::format("JPEG encoding failed: {}", tjGetErrorStr2(tj)));
  }
  return std::span<const std::uint8_t>(buffer_, size);
}

Expected<ColorImage> DecodeJpeg(std::span<const std::uint8_t> bytes) {
  ColorImage image;
  TELEMESH_RETURN_IF_ERROR(DecodeJpegInto(bytes, image));
  return image;
}

Expected<std::vector<std::uint8_t>> EncodeJpeg(ImageView<const Rgb8> image, int quality) {
  if (image.empty())
    return MakeError(ErrorCode::kInvalidArgument, "cannot encode an empty image as JPEG");
  if (quality < 1 || quality > 100) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("JPEG quality {} is not in 1-100", quality));
  }
  TjHandle tj(tjInitCompress());
  if (!tj.h) return MakeError(ErrorCode::kInternal, "TurboJPEG could not start");
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  const int rc = tjCompress2(tj.h, reinterpret_cast<const unsigned char*>(image.data()),
                             image.width(), static_cast<int>(image.stride() * 3), image.height(),
                             TJPF_RGB, &buf, &size, TJSAMP_420, quality, TJFLAG_FASTDCT);
  if (rc != 0) {
    if (buf) tjFree(buf);
    return MakeError(ErrorCode::kInternal,
                     fmt::format("JPEG encoding failed: {}", tjGetErrorStr2(tj.h)));
  }
  std::vector<std::uint8_t> out(buf, buf + size);
  tjFree(buf);
  return out;
}

}  // namespace telemesh::io
