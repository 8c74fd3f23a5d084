#include "telemesh/io/wav.hpp"

#include <cmath>
#include <cstring>
#include <limits>

#include <fmt/format.h>

#include "telemesh/io/file.hpp"

namespace telemesh::io {
namespace {

// The RIFF WAVE layout (Microsoft/IBM "Multimedia Programming Interface and Data Specifications
// 1.0", 1991, and the WAVE_FORMAT_EXTENSIBLE addendum): "RIFF" size "WAVE", then chunks of a
// 4-byte id, a u32 size and the data, padded to an even length.
constexpr std::uint16_t kFormatPcm = 0x0001;
constexpr std::uint16_t kFormatFloat = 0x0003;
constexpr std::uint16_t kFormatExtensible = 0xFFFE;
// The tail of the KSDATAFORMAT_SUBTYPE_* GUIDs, after their 2-byte format code and two zero bytes.
constexpr std::uint8_t kSubformatTail[12] = {0x00, 0x00, 0x10, 0x00, 0x80, 0x00,
                                             0x00, 0xAA, 0x00, 0x38, 0x9B, 0x71};
constexpr int kMaxChannels = 8;
constexpr std::uint32_t kMaxSampleRate = 768000;

Error BadWav(const std::string& what) { return Error{ErrorCode::kCorrupt, what}; }

std::uint16_t U16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
std::uint32_t U32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
void Put16(std::vector<std::uint8_t>& out, std::uint32_t v) {
  out.push_back(static_cast<std::uint8_t>(v));
  out.push_back(static_cast<std::uint8_t>(v >> 8));
}
void Put32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  Put16(out, v & 0xFFFF);
  Put16(out, v >> 16);
}
void PutId(std::vector<std::uint8_t>& out, const char* id) { out.insert(out.end(), id, id + 4); }

// A chunk id for messages: printable characters as they are, others as '?'.
std::string IdText(const std::uint8_t* p) {
  std::string s(4, '?');
  for (int i = 0; i < 4; ++i)
    if (p[i] >= 0x20 && p[i] < 0x7F) s[static_cast<std::size_t>(i)] = static_cast<char>(p[i]);
  return s;
}

// Reads the fmt chunk's fields (`size` bytes at `p`) into `info`.
Status ParseFmt(const std::uint8_t* p, std::uint32_t size, WavInfo& info) {
  if (size < 16)
    return Unexpected(BadWav(fmt::format("fmt chunk: size {} is below 16 bytes", size)));
  std::uint16_t tag = U16(p);
  const std::uint16_t channels = U16(p + 2);
  const std::uint32_t rate = U32(p + 4);
  const std::uint16_t block_align = U16(p + 12);
  const std::uint16_t bits = U16(p + 14);
  if (tag == kFormatExtensible) {
    if (size < 40) {
      return Unexpected(
          BadWav(fmt::format("fmt chunk: WAVE_FORMAT_EXTENSIBLE needs 40 bytes, has {}", size)));
    }
    const std::uint16_t cb_size = U16(p + 16);
    if (cb_size < 22) {
      return Unexpected(
          BadWav(fmt::format("fmt chunk: WAVE_FORMAT_EXTENSIBLE cbSize {} is below 22", cb_size)));
    }
    const std::uint16_t valid_bits = U16(p + 18);
    if (valid_bits > bits) {
      return Unexpected(BadWav(fmt::format(
          "fmt chunk: wValidBitsPerSample {} exceeds wBitsPerSample {}", valid_bits, bits)));
    }
    const std::uint8_t* guid = p + 24;
    if (guid[2] != 0 || guid[3] != 0 || std::memcmp(guid + 4, kSubformatTail, 12) != 0) {
      return Unexpected(Error{ErrorCode::kUnsupported,
                              "fmt chunk: SubFormat is not a KSDATAFORMAT_SUBTYPE GUID"});
    }
    tag = U16(guid);
    info.extensible = true;
  }
  if (channels == 0 || channels > kMaxChannels) {
    return Unexpected(
        Error{ErrorCode::kOutOfRange,
              fmt::format("fmt chunk: channels {} is not 1 .. {}", channels, kMaxChannels)});
  }
  if (rate == 0 || rate > kMaxSampleRate) {
    return Unexpected(
        Error{ErrorCode::kOutOfRange,
              fmt::format("fmt chunk: sample rate {} is not 1 .. {} Hz", rate, kMaxSampleRate)});
  }
  if (tag == kFormatPcm && (bits == 16 || bits == 24 || bits == 32)) {
    info.format = bits == 16   ? WavSampleFormat::kInt16
                  : bits == 24 ? WavSampleFormat::kInt24
                               : WavSampleFormat::kInt32;
  } else if (tag == kFormatFloat && bits == 32) {
    info.format = WavSampleFormat::kFloat32;
  } else {
    return Unexpected(
        Error{ErrorCode::kUnsupported,
              fmt::format("fmt chunk: format 0x{:04X} with {} bits per sample (telemesh reads PCM "
                          "16/24/32-bit and 32-bit float)",
                          tag, bits)});
  }
  const std::uint32_t expect_align = channels * (bits / 8u);
  if (block_align != expect_align) {
    return Unexpected(
        BadWav(fmt::format("fmt chunk: block align {} is not channels {} x {} bytes = {}",
                           block_align, channels, bits / 8, expect_align)));
  }
  info.channels = channels;
  info.sample_rate = rate;
  info.bits_per_sample = bits;
  return {};
}

// Walks the chunks and fills WavInfo (data_offset, frames).
Expected<WavInfo> Parse(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < 12) {
    return Unexpected(BadWav(
        fmt::format("WAV file of {} bytes is shorter than its 12-byte RIFF header", bytes.size())));
  }
  const std::uint8_t* b = bytes.data();
  if (std::memcmp(b, "RIFF", 4) != 0) {
    if (std::memcmp(b, "RF64", 4) == 0 || std::memcmp(b, "RIFX", 4) == 0) {
      return Unexpected(Error{ErrorCode::kUnsupported,
                              fmt::format("WAV: {} files are not supported", IdText(b))});
    }
    return Unexpected(BadWav(fmt::format("WAV: first 4 bytes '{}' are not 'RIFF'", IdText(b))));
  }
  if (std::memcmp(b + 8, "WAVE", 4) != 0)
    return Unexpected(BadWav(fmt::format("RIFF form type '{}' is not 'WAVE'", IdText(b + 8))));
  const std::uint32_t riff_size = U32(b + 4);
  if (riff_size < 4) return Unexpected(BadWav(fmt::format("RIFF size {} is below 4", riff_size)));
  if (std::uint64_t{riff_size} + 8 > bytes.size()) {
    return Unexpected(BadWav(fmt::format("RIFF size {} needs {} bytes, the file has {} (truncated)",
                                         riff_size, std::uint64_t{riff_size} + 8, bytes.size())));
  }
  const std::size_t end = std::size_t{riff_size} + 8;
  WavInfo info;
  bool have_fmt = false;
  std::size_t pos = 12;
  while (pos < end) {
    if (end - pos < 8) {
      return Unexpected(
          BadWav(fmt::format("chunk header at byte {}: {} bytes left, 8 needed", pos, end - pos)));
    }
    const std::uint8_t* h = b + pos;
    const std::uint32_t size = U32(h + 4);
    const std::size_t body = pos + 8;
    if (size > end - body) {
      return Unexpected(BadWav(fmt::format("{} chunk at byte {}: size {} exceeds the {} bytes left",
                                           IdText(h), pos, size, end - body)));
    }
    if (std::memcmp(h, "fmt ", 4) == 0) {
      if (have_fmt) return Unexpected(BadWav(fmt::format("second fmt chunk at byte {}", pos)));
      TELEMESH_RETURN_IF_ERROR(ParseFmt(b + body, size, info));
      have_fmt = true;
    } else if (std::memcmp(h, "data", 4) == 0) {
      if (!have_fmt) return Unexpected(BadWav("data chunk comes before the fmt chunk"));
      const std::uint32_t align = static_cast<std::uint32_t>(info.channels) *
                                  static_cast<std::uint32_t>(info.bits_per_sample / 8);
      if (size % align != 0) {
        return Unexpected(BadWav(fmt::format(
            "data chunk: size {} is not a whole number of {}-byte frames", size, align)));
      }
      info.frames = size / align;
      info.data_offset = body;
      return info;
    }
    // Unknown chunks (LIST, fact, cue, ...) are skipped, with their pad byte if the file has it.
    pos = body + size + (size & 1u);
  }
  if (!have_fmt) return Unexpected(BadWav("WAV has no fmt chunk"));
  return Unexpected(BadWav("WAV has no data chunk"));
}

std::int16_t ClampRound16(double v) {
  const double r = std::round(v);  // ties away from zero
  if (r > 32767.0) return 32767;
  if (r < -32768.0) return -32768;
  return static_cast<std::int16_t>(r);
}

std::int32_t I24(const std::uint8_t* p) {
  const std::uint32_t u = static_cast<std::uint32_t>(p[0]) |
                          (static_cast<std::uint32_t>(p[1]) << 8) |
                          (static_cast<std::uint32_t>(p[2]) << 16);
  return static_cast<std::int32_t>(u << 8) >> 8;  // sign-extend
}

// Converts every sample with `convert(raw pointer) -> T`; checks floats for finiteness.
template <typename T, typename Convert>
Status ConvertAll(std::span<const std::uint8_t> bytes, const WavInfo& info, std::vector<T>& out,
                  Convert convert) {
  const std::size_t n =
      static_cast<std::size_t>(info.frames) * static_cast<std::size_t>(info.channels);
  const std::size_t width = static_cast<std::size_t>(info.bits_per_sample / 8);
  out.resize(n);
  const std::uint8_t* p = bytes.data() + info.data_offset;
  for (std::size_t i = 0; i < n; ++i, p += width) {
    if (info.format == WavSampleFormat::kFloat32) {
      float f;
      std::memcpy(&f, p, 4);
      if (!std::isfinite(f)) {
        return Unexpected(
            BadWav(fmt::format("data chunk: sample {} (frame {}, channel {}) is not finite", i,
                               i / static_cast<std::size_t>(info.channels),
                               i % static_cast<std::size_t>(info.channels))));
      }
    }
    out[i] = convert(p);
  }
  return {};
}

float ToFloat(const std::uint8_t* p, WavSampleFormat format) {
  switch (format) {
    case WavSampleFormat::kInt16:
      return static_cast<float>(static_cast<std::int16_t>(U16(p))) / 32768.0f;
    case WavSampleFormat::kInt24:
      return static_cast<float>(I24(p)) / 8388608.0f;
    case WavSampleFormat::kInt32:
      return static_cast<float>(static_cast<double>(static_cast<std::int32_t>(U32(p))) /
                                2147483648.0);
    case WavSampleFormat::kFloat32: {
      float f;
      std::memcpy(&f, p, 4);
      return f;
    }
  }
  return 0.0f;
}

std::int16_t ToInt16(const std::uint8_t* p, WavSampleFormat format) {
  switch (format) {
    case WavSampleFormat::kInt16:
      return static_cast<std::int16_t>(U16(p));
    case WavSampleFormat::kInt24:
      return ClampRound16(static_cast<double>(I24(p)) / 256.0);
    case WavSampleFormat::kInt32:
      return ClampRound16(static_cast<double>(static_cast<std::int32_t>(U32(p))) / 65536.0);
    case WavSampleFormat::kFloat32: {
      float f;
      std::memcpy(&f, p, 4);
      return ClampRound16(static_cast<double>(f) * 32768.0);
    }
  }
  return 0;
}

}  // namespace

Expected<WavInfo> ParseWavHeader(std::span<const std::uint8_t> bytes) { return Parse(bytes); }

Expected<WavAudio> DecodeWav(std::span<const std::uint8_t> bytes) {
  TELEMESH_ASSIGN_OR_RETURN(const WavInfo info, Parse(bytes));
  WavAudio a;
  a.sample_rate = info.sample_rate;
  a.channels = info.channels;
  a.stored_as = info.format;
  TELEMESH_RETURN_IF_ERROR(ConvertAll(
      bytes, info, a.samples, [&](const std::uint8_t* p) { return ToInt16(p, info.format); }));
  return a;
}

Expected<WavAudioF> DecodeWavFloat(std::span<const std::uint8_t> bytes) {
  TELEMESH_ASSIGN_OR_RETURN(const WavInfo info, Parse(bytes));
  WavAudioF a;
  a.sample_rate = info.sample_rate;
  a.channels = info.channels;
  a.stored_as = info.format;
  TELEMESH_RETURN_IF_ERROR(ConvertAll(
      bytes, info, a.samples, [&](const std::uint8_t* p) { return ToFloat(p, info.format); }));
  return a;
}

Expected<std::vector<std::uint8_t>> EncodeWav(std::span<const std::int16_t> samples,
                                              std::uint32_t sample_rate, int channels) {
  if (channels < 1 || channels > kMaxChannels) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("WAV: channels {} is not 1 .. {}", channels, kMaxChannels));
  }
  if (sample_rate == 0 || sample_rate > kMaxSampleRate) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("WAV: sample rate {} is not 1 .. {} Hz", sample_rate, kMaxSampleRate));
  }
  const std::size_t ch = static_cast<std::size_t>(channels);
  if (samples.size() % ch != 0) {
    return MakeError(ErrorCode::kInvalidArgument,
                     fmt::format("WAV: {} samples are not a whole number of {}-channel frames",
                                 samples.size(), channels));
  }
  const bool extensible = channels > 2;
  const std::uint32_t fmt_size = extensible ? 40 : 16;
  const std::uint64_t data_size = std::uint64_t{samples.size()} * 2;
  const std::uint64_t riff_size = 4 + (8 + fmt_size) + 8 + data_size + (data_size & 1);
  if (riff_size > std::numeric_limits<std::uint32_t>::max()) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        fmt::format("WAV: {} samples exceed the 4 GiB a RIFF file holds", samples.size()));
  }
  std::vector<std::uint8_t> out;
  out.reserve(static_cast<std::size_t>(riff_size) + 8);
  PutId(out, "RIFF");
  Put32(out, static_cast<std::uint32_t>(riff_size));
  PutId(out, "WAVE");
  PutId(out, "fmt ");
  Put32(out, fmt_size);
  Put16(out, extensible ? kFormatExtensible : kFormatPcm);
  Put16(out, static_cast<std::uint32_t>(channels));
  Put32(out, sample_rate);
  Put32(out, sample_rate * static_cast<std::uint32_t>(channels) * 2);  // byte rate
  Put16(out, static_cast<std::uint32_t>(channels) * 2);                // block align
  Put16(out, 16);
  if (extensible) {
    Put16(out, 22);  // cbSize
    Put16(out, 16);  // valid bits
    Put32(out, 0);   // channel mask: unassigned
    Put16(out, kFormatPcm);
    Put16(out, 0);
    out.insert(out.end(), std::begin(kSubformatTail), std::end(kSubformatTail));
  }
  PutId(out, "data");
  Put32(out, static_cast<std::uint32_t>(data_size));
  for (const std::int16_t s : samples) Put16(out, static_cast<std::uint16_t>(s));
  return out;
}

Expected<WavAudio> ReadWav(const std::filesystem::path& path) {
  return DecodeFile(path, DecodeWav);
}

Expected<WavInfo> ReadWavHeader(const std::filesystem::path& path) {
  return DecodeFile(path, ParseWavHeader);
}

Status WriteWav(const std::filesystem::path& path, std::span<const std::int16_t> samples,
                std::uint32_t sample_rate, int channels) {
  TELEMESH_ASSIGN_OR_RETURN(const auto bytes, EncodeWav(samples, sample_rate, channels));
  return WriteFileAtomic(path, std::span<const std::uint8_t>(bytes));
}

}  // namespace telemesh::io
