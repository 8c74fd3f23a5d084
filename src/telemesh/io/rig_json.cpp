#include "telemesh/io/rig_json.hpp"

#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "telemesh/io/file.hpp"

namespace telemesh::io {
namespace {

using nlohmann::json;
constexpr int kRigFormatVersion = 1;

// A cursor into the document that knows its own path for error messages.
struct Field {
  const json& value;
  std::string path;
};

Error FieldError(ErrorCode code, const std::string& path, const std::string& what) {
  return Error{code, path.empty() ? what : fmt::format("{}: {}", path, what)};
}

std::string Brief(const json& v) {
  std::string s = v.dump();
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  return s;
}

Expected<Field> Member(const Field& obj, std::string_view key) {
  if (!obj.value.is_object())
    return Unexpected(FieldError(ErrorCode::kCorrupt, obj.path, "is not an object"));
  auto it = obj.value.find(std::string(key));
  if (it == obj.value.end()) {
    return Unexpected(
        FieldError(ErrorCode::kNotFound, obj.path, fmt::format("missing field '{}'", key)));
  }
  return Field{*it, obj.path.empty() ? std::string(key) : obj.path + "." + std::string(key)};
}

Expected<double> Number(const Field& obj, std::string_view key) {
  TELEMESH_ASSIGN_OR_RETURN(Field f, Member(obj, key));
  if (!f.value.is_number()) {
    return Unexpected(
        FieldError(ErrorCode::kCorrupt, f.path, fmt::format("{} is not a number", Brief(f.value))));
  }
  const double v = f.value.get<double>();
  if (!std::isfinite(v))
    return Unexpected(FieldError(ErrorCode::kOutOfRange, f.path, "is not finite"));
  return v;
}

Expected<double> NumberOr(const Field& obj, std::string_view key, double fallback) {
  if (!obj.value.contains(std::string(key))) return fallback;
  return Number(obj, key);
}

Expected<int> PositiveInt(const Field& obj, std::string_view key) {
  TELEMESH_ASSIGN_OR_RETURN(Field f, Member(obj, key));
  if (!f.value.is_number_integer() || f.value.get<std::int64_t>() <= 0 ||
      f.value.get<std::int64_t>() > 65535) {
    return Unexpected(
        FieldError(ErrorCode::kOutOfRange, f.path,
                   fmt::format("{} is not an image size in 1-65535", Brief(f.value))));
  }
  return static_cast<int>(f.value.get<std::int64_t>());
}

Expected<CameraModel> ParseCamera(const Field& f) {
  CameraModel cam;
  PinholeIntrinsics& k = cam.intrinsics;
  TELEMESH_ASSIGN_OR_RETURN(k.width, PositiveInt(f, "width"));
  TELEMESH_ASSIGN_OR_RETURN(k.height, PositiveInt(f, "height"));
  TELEMESH_ASSIGN_OR_RETURN(k.fx, Number(f, "fx"));
  TELEMESH_ASSIGN_OR_RETURN(k.fy, Number(f, "fy"));
  TELEMESH_ASSIGN_OR_RETURN(k.cx, Number(f, "cx"));
  TELEMESH_ASSIGN_OR_RETURN(k.cy, Number(f, "cy"));
  if (auto st = k.Validate(); !st) return Unexpected(st.error().WithContext(f.path));
  if (f.value.contains("distortion")) {
    TELEMESH_ASSIGN_OR_RETURN(Field d, Member(f, "distortion"));
    if (!d.value.is_array() || d.value.size() > 8) {
      return Unexpected(
          FieldError(ErrorCode::kCorrupt, d.path,
                     "must be an array of at most 8 numbers (k1 k2 p1 p2 k3 k4 k5 k6)"));
    }
    double c[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    for (std::size_t i = 0; i < d.value.size(); ++i) {
      if (!d.value[i].is_number() || !std::isfinite(d.value[i].get<double>())) {
        return Unexpected(FieldError(ErrorCode::kCorrupt, fmt::format("{}[{}]", d.path, i),
                                     fmt::format("{} is not a finite number", Brief(d.value[i]))));
      }
      c[i] = d.value[i].get<double>();
    }
    cam.distortion = {c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]};
  }
  return cam;
}

Expected<Transform3d> ParseTransform(const Field& obj, std::string_view key) {
  if (!obj.value.contains(std::string(key))) return Transform3d::Identity();
  TELEMESH_ASSIGN_OR_RETURN(Field f, Member(obj, key));
  if (!f.value.is_array() || f.value.size() != 16) {
    return Unexpected(
        FieldError(ErrorCode::kCorrupt, f.path, "must be 16 numbers (a row-major 4x4 matrix)"));
  }
  Eigen::Matrix4d m;
  for (int i = 0; i < 16; ++i) {
    const json& v = f.value[static_cast<std::size_t>(i)];
    if (!v.is_number()) {
      return Unexpected(FieldError(ErrorCode::kCorrupt, fmt::format("{}[{}]", f.path, i),
                                   fmt::format("{} is not a number", Brief(v))));
    }
    m(i / 4, i % 4) = v.get<double>();
  }
  auto T = Transform3d::FromMatrixChecked(m);
  if (!T) return Unexpected(T.error().WithContext(f.path));
  return *T;
}

json CameraToJson(const CameraModel& cam) {
  const PinholeIntrinsics& k = cam.intrinsics;
  json j = {{"width", k.width}, {"height", k.height}, {"fx", k.fx},
            {"fy", k.fy},       {"cx", k.cx},         {"cy", k.cy}};
  if (!cam.distortion.IsZero()) {
    const Distortion& d = cam.distortion;
    j["distortion"] = {d.k1, d.k2, d.p1, d.p2, d.k3, d.k4, d.k5, d.k6};
  }
  return j;
}

json TransformToJson(const Transform3d& T) {
  const Eigen::Matrix4d m = T.ToMatrix();
  json a = json::array();
  for (int i = 0; i < 16; ++i) a.push_back(m(i / 4, i % 4));
  return a;
}

}  // namespace

Expected<Rig> ParseRigJson(std::string_view text, std::string_view source_name) {
  auto with_source = [&](Error e) { return Unexpected(e.WithContext(source_name)); };
  const json doc = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) return with_source(Error{ErrorCode::kCorrupt, "is not valid JSON"});
  const Field root{doc, ""};
  if (!doc.is_object())
    return with_source(Error{ErrorCode::kCorrupt, "top level is not a JSON object"});
  if (doc.contains("version")) {
    const json& v = doc["version"];
    if (!v.is_number_integer() || v.get<std::int64_t>() != kRigFormatVersion) {
      return with_source(
          Error{ErrorCode::kUnsupported,
                fmt::format("version: {} is not a supported rig format version (expected {})",
                            Brief(v), kRigFormatVersion)});
    }
  }
  auto sensors_field = Member(root, "sensors");
  if (!sensors_field) return with_source(sensors_field.error());
  if (!sensors_field->value.is_array() || sensors_field->value.empty()) {
    return with_source(Error{ErrorCode::kCorrupt, "sensors: must be a non-empty array"});
  }
  if (sensors_field->value.size() > 64) {
    return with_source(Error{ErrorCode::kOutOfRange,
                             fmt::format("sensors: {} sensors is more than the 64 a rig may have",
                                         sensors_field->value.size())});
  }
  Rig rig;
  for (std::size_t i = 0; i < sensors_field->value.size(); ++i) {
    const Field s{sensors_field->value[i], fmt::format("sensors[{}]", i)};
    if (!s.value.is_object())
      return with_source(Error{ErrorCode::kCorrupt, s.path + ": is not an object"});
    SensorCalibration cal;
    auto name = Member(s, "name");
    if (!name) return with_source(name.error());
    if (!name->value.is_string())
      return with_source(Error{ErrorCode::kCorrupt, name->path + ": is not a string"});
    cal.name = name->value.get<std::string>();
    auto depth_field = Member(s, "depth_camera");
    if (!depth_field) return with_source(depth_field.error());
    auto depth = ParseCamera(*depth_field);
    if (!depth) return with_source(depth.error());
    cal.depth_camera = *depth;
    if (s.value.contains("color_camera")) {
      auto color = ParseCamera(Field{s.value["color_camera"], s.path + ".color_camera"});
      if (!color) return with_source(color.error());
      cal.color_camera = *color;
    } else {
      cal.color_camera = cal.depth_camera;
    }
    auto T_rig_depth = ParseTransform(s, "T_rig_depth");
    if (!T_rig_depth) return with_source(T_rig_depth.error());
    cal.T_rig_depth = *T_rig_depth;
    auto T_color_depth = ParseTransform(s, "T_color_depth");
    if (!T_color_depth) return with_source(T_color_depth.error());
    cal.T_color_depth = *T_color_depth;
    auto scale = NumberOr(s, "depth_units_per_m", 1000.0);
    if (!scale) return with_source(scale.error());
    if (!(*scale > 0) || *scale > 1e6) {
      return with_source(
          Error{ErrorCode::kOutOfRange,
                fmt::format("{}.depth_units_per_m: {} is not a positive scale", s.path, *scale)});
    }
    cal.depth_units_per_m = static_cast<float>(*scale);
    auto min_d = NumberOr(s, "min_depth_m", 0.0);
    auto max_d = NumberOr(s, "max_depth_m", 0.0);
    if (!min_d) return with_source(min_d.error());
    if (!max_d) return with_source(max_d.error());
    cal.min_depth_m = *min_d;
    cal.max_depth_m = *max_d;
    rig.sensors.push_back(std::move(cal));
  }
  if (auto st = rig.Validate(); !st) return with_source(st.error());
  return rig;
}

Expected<Rig> ReadRigJson(const std::filesystem::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(path, 16u << 20));
  return ParseRigJson(text, path.string());
}

std::string RigToJson(const Rig& rig) {
  json sensors = json::array();
  for (const SensorCalibration& s : rig.sensors) {
    sensors.push_back({{"name", s.name},
                       {"depth_units_per_m", s.depth_units_per_m},
                       {"min_depth_m", s.min_depth_m},
                       {"max_depth_m", s.max_depth_m},
                       {"depth_camera", CameraToJson(s.depth_camera)},
                       {"color_camera", CameraToJson(s.color_camera)},
                       {"T_rig_depth", TransformToJson(s.T_rig_depth)},
                       {"T_color_depth", TransformToJson(s.T_color_depth)}});
  }
  json doc = {{"format", "telemesh-rig"}, {"version", kRigFormatVersion}, {"sensors", sensors}};
  return doc.dump(2) + "\n";
}

Status WriteRigJson(const std::filesystem::path& path, const Rig& rig) {
  return WriteFileAtomic(path, RigToJson(rig));
}

}  // namespace telemesh::io
