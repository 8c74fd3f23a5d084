#include "telemesh/codec/messages.hpp"

#include <cmath>
#include <limits>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/io/rig_json.hpp"

namespace telemesh::codec {
namespace {

using nlohmann::json;

std::vector<std::uint8_t> Bytes(const json& j) {
  const std::string s = j.dump();
  return {s.begin(), s.end()};
}

// Reads the fields of one JSON message; the first problem is kept and names message and field.
class Reader {
 public:
  Reader(std::string_view message, std::span<const std::uint8_t> payload) : message_(message) {
    doc_ = json::parse(payload.begin(), payload.end(), nullptr, /*allow_exceptions=*/false);
    if (doc_.is_discarded()) {
      Fail(ErrorCode::kCorrupt, "payload is not JSON");
    } else if (!doc_.is_object()) {
      Fail(ErrorCode::kCorrupt, "payload is not a JSON object");
    }
  }
  bool ok() const { return !error_; }
  const Error& error() const { return *error_; }
  const json& doc() const { return doc_; }

  void String(const char* field, std::string& out, std::size_t max_length, bool required = false) {
    const json* v = Find(field, required);
    if (!v) return;
    if (!v->is_string())
      return Fail(ErrorCode::kCorrupt, fmt::format("{}: is not a string", field));
    const auto& s = v->get_ref<const std::string&>();
    if (s.size() > max_length) {
      return Fail(ErrorCode::kOutOfRange,
                  fmt::format("{}: {} characters, at most {}", field, s.size(), max_length));
    }
    out = s;
  }
  template <typename T>
  void Integer(const char* field, T& out, bool required = false) {
    const json* v = Find(field, required);
    if (!v) return;
    if (!v->is_number_integer()) {
      return Fail(ErrorCode::kCorrupt, fmt::format("{}: {} is not an integer", field, v->dump()));
    }
    if constexpr (std::is_unsigned_v<T>) {
      if (v->is_number_unsigned() || v->get<std::int64_t>() >= 0) {
        const std::uint64_t u = v->get<std::uint64_t>();
        if (u <= std::numeric_limits<T>::max()) {
          out = static_cast<T>(u);
          return;
        }
      }
    } else {
      if (!v->is_number_unsigned() || v->get<std::uint64_t>() <= std::uint64_t{INT64_MAX}) {
        const std::int64_t s = v->get<std::int64_t>();
        if (s >= std::numeric_limits<T>::min() && s <= std::numeric_limits<T>::max()) {
          out = static_cast<T>(s);
          return;
        }
      }
    }
    Fail(ErrorCode::kOutOfRange, fmt::format("{}: {} is out of range", field, v->dump()));
  }
  template <typename T>
  void Number(const char* field, T& out, double lo, double hi) {
    const json* v = Find(field, false);
    if (!v) return;
    if (!v->is_number()) {
      return Fail(ErrorCode::kCorrupt, fmt::format("{}: {} is not a number", field, v->dump()));
    }
    const double d = v->get<double>();
    if (!std::isfinite(d) || d < lo || d > hi) {
      return Fail(ErrorCode::kOutOfRange,
                  fmt::format("{}: {} is outside [{}, {}]", field, v->dump(), lo, hi));
    }
    out = static_cast<T>(d);
  }
  void Fail(ErrorCode code, std::string what) {
    if (!error_) error_ = Error{code, fmt::format("{} message: {}", message_, what)};
  }

 private:
  const json* Find(const char* field, bool required) {
    if (error_) return nullptr;
    auto it = doc_.find(field);
    if (it == doc_.end() || it->is_null()) {
      if (required) Fail(ErrorCode::kCorrupt, fmt::format("{}: missing", field));
      return nullptr;
    }
    return &*it;
  }
  std::string_view message_;
  json doc_;
  std::optional<Error> error_;
};

template <typename T>
Expected<T> Done(const Reader& r, T value) {
  if (!r.ok()) return Unexpected(r.error());
  return value;
}

json PoseJson(const Transform3d& T) {
  json a = json::array();
  const Eigen::Matrix4d M = T.ToMatrix();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) a.push_back(M(r, c));
  }
  return a;
}

}  // namespace

bool IsValidRoomName(std::string_view room) {
  if (room.empty() || room.size() > kMaxNameLength) return false;
  for (char c : room) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '-' || c == '.';
    if (!ok) return false;
  }
  return true;
}

std::vector<std::uint8_t> ToPayload(const Hello& m) {
  return Bytes({{"role", m.role == Role::kPublisher ? "publisher" : "viewer"},
                {"room", m.room},
                {"token", m.token},
                {"name", m.name},
                {"client_time_ns", m.client_time_ns},
                {"max_kbps", m.max_kbps}});
}
Expected<Hello> ParseHello(std::span<const std::uint8_t> payload) {
  Reader r("hello", payload);
  Hello m;
  std::string role;
  r.String("role", role, 16, true);
  if (r.ok()) {
    if (role == "publisher") {
      m.role = Role::kPublisher;
    } else if (role == "viewer") {
      m.role = Role::kViewer;
    } else {
      r.Fail(ErrorCode::kCorrupt, fmt::format("role: '{}' is not publisher or viewer", role));
    }
  }
  r.String("room", m.room, kMaxNameLength, true);
  if (r.ok() && !IsValidRoomName(m.room)) {
    r.Fail(ErrorCode::kInvalidArgument,
           fmt::format("room: '{}' is not 1-64 characters of A-Z a-z 0-9 _ . -", m.room));
  }
  r.String("token", m.token, kMaxTokenLength);
  r.String("name", m.name, kMaxNameLength);
  r.Integer("client_time_ns", m.client_time_ns);
  r.Integer("max_kbps", m.max_kbps);
  return Done(r, std::move(m));
}

std::vector<std::uint8_t> ToPayload(const Welcome& m) {
  return Bytes({{"client_id", m.client_id},
                {"client_time_ns", m.client_time_ns},
                {"relay_receive_ns", m.relay_receive_ns},
                {"relay_send_ns", m.relay_send_ns}});
}
Expected<Welcome> ParseWelcome(std::span<const std::uint8_t> payload) {
  Reader r("welcome", payload);
  Welcome m;
  r.Integer("client_id", m.client_id, true);
  r.Integer("client_time_ns", m.client_time_ns);
  r.Integer("relay_receive_ns", m.relay_receive_ns);
  r.Integer("relay_send_ns", m.relay_send_ns);
  return Done(r, m);
}

std::vector<std::uint8_t> ToPayload(const StreamInfo& m) {
  json j = {{"stream_id", m.stream_id},
            {"kind", m.kind},
            {"geometry", m.geometry},
            {"appearance", m.appearance},
            {"tier", m.tier},
            {"voxel_m", m.voxel_m},
            {"T_room_rig", PoseJson(m.T_room_rig)},
            {"sample_rate", m.sample_rate},
            {"channels", m.channels},
            {"frame_ms", m.frame_ms}};
  if (m.rig) j["rig"] = json::parse(io::RigToJson(*m.rig));
  return Bytes(j);
}
Expected<StreamInfo> ParseStreamInfo(std::span<const std::uint8_t> payload) {
  Reader r("stream info", payload);
  StreamInfo m;
  r.Integer("stream_id", m.stream_id, true);
  r.String("kind", m.kind, 16);
  if (r.ok() && m.kind != "mesh" && m.kind != "audio" && m.kind != "map" && m.kind != "scan") {
    r.Fail(ErrorCode::kCorrupt, fmt::format("kind: '{}' is not mesh, audio, map or scan", m.kind));
  }
  r.String("geometry", m.geometry, kMaxNameLength);
  r.String("appearance", m.appearance, kMaxNameLength);
  r.Integer("tier", m.tier);
  r.Number("voxel_m", m.voxel_m, 0.0, 1.0);
  r.Integer("sample_rate", m.sample_rate);
  r.Integer("channels", m.channels);
  r.Integer("frame_ms", m.frame_ms);
  if (r.ok()) {
    auto pose = r.doc().find("T_room_rig");
    if (pose != r.doc().end()) {
      if (!pose->is_array() || pose->size() != 16) {
        r.Fail(ErrorCode::kCorrupt, "T_room_rig: is not an array of 16 numbers");
      } else {
        Eigen::Matrix4d M;
        for (int i = 0; i < 16 && r.ok(); ++i) {
          const json& v = (*pose)[static_cast<std::size_t>(i)];
          if (!v.is_number() || !std::isfinite(v.get<double>())) {
            r.Fail(ErrorCode::kCorrupt,
                   fmt::format("T_room_rig[{}]: {} is not a finite number", i, v.dump()));
          } else {
            M(i / 4, i % 4) = v.get<double>();
          }
        }
        if (r.ok()) {
          auto T = Transform3d::FromMatrixChecked(M);
          if (!T) {
            r.Fail(ErrorCode::kInvalidArgument,
                   fmt::format("T_room_rig: is not a rigid transform ({})", T.error().message));
          } else {
            m.T_room_rig = *T;
          }
        }
      }
    }
    auto rig = r.doc().find("rig");
    if (r.ok() && rig != r.doc().end() && !rig->is_null()) {
      auto parsed = io::ParseRigJson(rig->dump(), "stream info message: rig");
      if (!parsed) {
        r.Fail(parsed.error().code, parsed.error().message);
      } else {
        m.rig = std::move(*parsed);
      }
    }
  }
  return Done(r, std::move(m));
}

std::vector<std::uint8_t> ToPayload(const Stats& m) {
  return Bytes({{"client_time_ns", m.client_time_ns},
                {"relay_receive_ns", m.relay_receive_ns},
                {"relay_send_ns", m.relay_send_ns},
                {"echo_client_time_ns", m.echo_client_time_ns},
                {"kbps", m.kbps},
                {"frame_ms", m.frame_ms},
                {"tier", m.tier},
                {"dropped", m.dropped},
                {"queued", m.queued},
                {"viewers", m.viewers},
                {"wanted_tier", m.wanted_tier}});
}
Expected<Stats> ParseStats(std::span<const std::uint8_t> payload) {
  Reader r("stats", payload);
  Stats m;
  r.Integer("client_time_ns", m.client_time_ns);
  r.Integer("relay_receive_ns", m.relay_receive_ns);
  r.Integer("relay_send_ns", m.relay_send_ns);
  r.Integer("echo_client_time_ns", m.echo_client_time_ns);
  r.Number("kbps", m.kbps, 0.0, 1e9);
  r.Number("frame_ms", m.frame_ms, 0.0, 1e7);
  r.Integer("tier", m.tier);
  r.Integer("dropped", m.dropped);
  r.Integer("queued", m.queued);
  r.Integer("viewers", m.viewers);
  r.Integer("wanted_tier", m.wanted_tier);
  return Done(r, m);
}

std::vector<std::uint8_t> ToPayload(const Control& m) {
  return Bytes({{"action", m.action}, {"tier", m.tier}, {"max_kbps", m.max_kbps}});
}
Expected<Control> ParseControl(std::span<const std::uint8_t> payload) {
  Reader r("control", payload);
  Control m;
  r.String("action", m.action, kMaxNameLength, true);
  if (r.ok() && m.action != "tier" && m.action != "auto" && m.action != "keyframe" &&
      m.action != "bitrate" && m.action != "pause" && m.action != "resume") {
    r.Fail(ErrorCode::kCorrupt,
           fmt::format("action: '{}' is not tier, auto, keyframe, bitrate, pause or resume",
                       m.action));
  }
  r.Integer("tier", m.tier);
  r.Integer("max_kbps", m.max_kbps);
  return Done(r, std::move(m));
}

std::vector<std::uint8_t> ToPayload(const Bye& m) { return Bytes({{"reason", m.reason}}); }
Expected<Bye> ParseBye(std::span<const std::uint8_t> payload) {
  Reader r("bye", payload);
  Bye m;
  r.String("reason", m.reason, kMaxTextLength);
  return Done(r, std::move(m));
}

std::vector<std::uint8_t> ToPayload(const ErrorMessage& m) {
  return Bytes({{"code", m.code}, {"message", m.message}});
}
Expected<ErrorMessage> ParseErrorMessage(std::span<const std::uint8_t> payload) {
  Reader r("error", payload);
  ErrorMessage m;
  r.String("code", m.code, kMaxNameLength, true);
  r.String("message", m.message, kMaxTextLength);
  return Done(r, std::move(m));
}

}  // namespace telemesh::codec
