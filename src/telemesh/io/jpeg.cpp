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

}  // namespace

Status DecodeJpegInto(std::span<const std::uint8_t> bytes, ColorImage& image) {
  if (bytes.size() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8) {
    return MakeError(ErrorCode::kCorrupt, "not a JPEG file (no SOI marker)");
  }
  TjHandle tj(tjInitDecompress());
  if (!tj.h) return MakeError(ErrorCode::kInternal, "TurboJPEG could not start");
  int width = 0, height = 0, subsamp = 0, colorspace = 0;
  if (tjDecompressHeader3(tj.h, bytes.data(), static_cast<unsigned long>(bytes.size()), &width,
                          &height, &subsamp, &colorspace) != 0) {
    return MakeError(ErrorCode::kCorrupt, fmt::format("bad JPEG header: {}", tjGetErrorStr2(tj.h)));
  }
  if (width <= 0 || height <= 0 || static_cast<std::int64_t>(width) * height > kMaxImagePixels) {
    return MakeError(
        ErrorCode::kOutOfRange,
        fmt::format("JPEG of {} x {} pixels exceeds the limit of 2^28 pixels", width, height));
  }
  image.Resize(width, height);  // keeps the allocation when it is big enough (per-frame reuse)
  if (tjDecompress2(tj.h, bytes.data(), static_cast<unsigned long>(bytes.size()),
                    reinterpret_cast<unsigned char*>(image.data()), width, width * 3, height,
                    TJPF_RGB, TJFLAG_ACCURATEDCT) != 0) {
    // Warnings (e.g. a few bytes of trailing garbage) still decode; errors do not.
    if (tjGetErrorCode(tj.h) == TJERR_FATAL) {
      return MakeError(ErrorCode::kCorrupt, fmt::format("bad JPEG data: {}", tjGetErrorStr2(tj.h)));
    }
  }
  return {};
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
