#include <algorithm>
#include <cctype>

#include "telemesh/io/file.hpp"
#include "telemesh/io/image_codec.hpp"

namespace telemesh::io {
namespace fs = std::filesystem;
namespace {

std::string LowerExtension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

template <typename T>
Expected<T> Named(const fs::path& path, Expected<T> result) {
  if (!result) return Unexpected(result.error().WithContext(path.string()));
  return result;
}

enum class Format { kPng, kJpeg, kTiff, kPnm };

// The extension decides; an unknown one is decided by the signature (PNG when nothing matches, so
// that the error says "not a PNG file").
Format Kind(const std::string& ext, std::span<const std::uint8_t> b) {
  if (ext == ".png") return Format::kPng;
  if (ext == ".jpg" || ext == ".jpeg") return Format::kJpeg;
  if (ext == ".tif" || ext == ".tiff") return Format::kTiff;
  if (ext == ".pgm" || ext == ".ppm" || ext == ".pnm") return Format::kPnm;
  if (b.size() >= 2 && b[0] == 0xFF && b[1] == 0xD8) return Format::kJpeg;
  if (b.size() >= 4 && ((b[0] == 'I' && b[1] == 'I' && b[2] == 42 && b[3] == 0) ||
                        (b[0] == 'M' && b[1] == 'M' && b[2] == 0 && b[3] == 42)))
    return Format::kTiff;
  if (b.size() >= 2 && b[0] == 'P' && (b[1] == '2' || b[1] == '5' || b[1] == '6'))
    return Format::kPnm;
  return Format::kPng;
}

Status Write(const fs::path& path, Expected<std::vector<std::uint8_t>> bytes) {
  if (!bytes) return Unexpected(bytes.error().WithContext(path.string()));
  return WriteFileAtomic(path, *bytes);
}

Status NamedStatus(const fs::path& path, Status st) {
  if (!st) return Unexpected(st.error().WithContext(path.string()));
  return {};
}

}  // namespace

Expected<Image<std::uint16_t>> ReadDepthImage(const fs::path& path) {
  Image<std::uint16_t> out;
  TELEMESH_RETURN_IF_ERROR(ReadDepthImageInto(path, out));
  return out;
}

Expected<ColorImage> ReadColorImage(const fs::path& path) {
  ColorImage out;
  TELEMESH_RETURN_IF_ERROR(ReadColorImageInto(path, out));
  return out;
}

Expected<Image<std::uint8_t>> ReadMaskPng(const fs::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
  return Named(path, DecodePngGray8(bytes));
}

Status ReadDepthImageInto(const fs::path& path, Image<std::uint16_t>& out) {
  TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
  Status st;
  switch (Kind(LowerExtension(path), bytes)) {
    case Format::kTiff:
      st = DecodeTiffGray16Into(bytes, out);
      break;
    case Format::kPnm:
      st = DecodePgm16Into(bytes, out);
      break;
    case Format::kJpeg:
      st = MakeError(ErrorCode::kUnsupported, "a JPEG cannot hold depth (16-bit PNG, TIFF or PGM)");
      break;
    case Format::kPng:
      st = DecodePngGray16Into(bytes, out);
      break;
  }
  return NamedStatus(path, std::move(st));
}

Status ReadColorImageInto(const fs::path& path, ColorImage& out) {
  TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
  Status st;
  switch (Kind(LowerExtension(path), bytes)) {
    case Format::kTiff:
      st = DecodeTiffRgbInto(bytes, out);
      break;
    case Format::kPnm:
      st = DecodePpmRgbInto(bytes, out);
      break;
    case Format::kJpeg:
      st = DecodeJpegInto(bytes, out);
      break;
    case Format::kPng:
      st = DecodePngRgbInto(bytes, out);
      break;
  }
  return NamedStatus(path, std::move(st));
}

Expected<Image<std::uint16_t>> ReadDepthPng(const fs::path& path) { return ReadDepthImage(path); }
Status ReadDepthPngInto(const fs::path& path, Image<std::uint16_t>& out) {
  return ReadDepthImageInto(path, out);
}

Status WriteDepthPng(const fs::path& path, ImageView<const std::uint16_t> image, int level) {
  return Write(path, EncodePng(image, level));
}
Status WriteMaskPng(const fs::path& path, ImageView<const std::uint8_t> image, int level) {
  return Write(path, EncodePng(image, level));
}
Status WriteColorImage(const fs::path& path, ImageView<const Rgb8> image, int jpeg_quality) {
  const std::string ext = LowerExtension(path);
  if (ext == ".jpg" || ext == ".jpeg") return Write(path, EncodeJpeg(image, jpeg_quality));
  return Write(path, EncodePng(image, 6));
}

}  // namespace telemesh::io
