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

Status Write(const fs::path& path, Expected<std::vector<std::uint8_t>> bytes) {
  if (!bytes) return Unexpected(bytes.error().WithContext(path.string()));
  return WriteFileAtomic(path, *bytes);
}

}  // namespace

Expected<Image<std::uint16_t>> ReadDepthPng(const fs::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
  return Named(path, DecodePngGray16(bytes));
}

Expected<ColorImage> ReadColorImage(const fs::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
  const std::string ext = LowerExtension(path);
  if (ext == ".jpg" || ext == ".jpeg") return Named(path, DecodeJpeg(bytes));
  if (ext == ".png") return Named(path, DecodePngRgb(bytes));
  // Unknown extension: trust the signature.
  if (bytes.size() >= 2 && bytes[0] == 0xFF && bytes[1] == 0xD8)
    return Named(path, DecodeJpeg(bytes));
  return Named(path, DecodePngRgb(bytes));
}

Expected<Image<std::uint8_t>> ReadMaskPng(const fs::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
  return Named(path, DecodePngGray8(bytes));
}

namespace {

Status NamedStatus(const fs::path& path, Status st) {
  if (!st) return Unexpected(st.error().WithContext(path.string()));
  return {};
}

}  // namespace

Status ReadDepthPngInto(const fs::path& path, Image<std::uint16_t>& out) {
  TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
  return NamedStatus(path, DecodePngGray16Into(bytes, out));
}

Status ReadColorImageInto(const fs::path& path, ColorImage& out) {
  TELEMESH_ASSIGN_OR_RETURN(auto bytes, ReadFileBytes(path));
  const std::string ext = LowerExtension(path);
  const bool jpeg = ext == ".jpg" || ext == ".jpeg" ||
                    (ext != ".png" && bytes.size() >= 2 && bytes[0] == 0xFF && bytes[1] == 0xD8);
  return NamedStatus(path, jpeg ? DecodeJpegInto(bytes, out) : DecodePngRgbInto(bytes, out));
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
