#include "telemesh/io/trajectory.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <Eigen/SVD>

#include "telemesh/io/file.hpp"
#include "telemesh/io/text_util.hpp"

namespace telemesh::io {
namespace {

Error LineError(std::string_view source, std::size_t line, const std::string& what) {
  return Error{ErrorCode::kCorrupt, fmt::format("{}:{}: {}", source, line, what)};
}

Expected<Transform3d> CheckedMatrix(const Eigen::Matrix4d& m, std::string_view source,
                                    std::size_t line) {
  auto T = Transform3d::FromMatrixChecked(m, 1e-3);
  if (!T) return Unexpected(LineError(source, line, T.error().message));
  // Re-orthonormalize: files store rotations to ~1e-7, and later compositions expect a clean
  // rotation.
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(T->R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  T->R = svd.matrixU() * svd.matrixV().transpose();
  return *T;
}

}  // namespace

bool ParseSecondsToNs(std::string_view s, std::int64_t& ns) {
  s = Trim(s);
  if (s.empty()) return false;
  bool negative = false;
  if (s.front() == '-') {
    negative = true;
    s.remove_prefix(1);
  }
  const std::size_t dot = s.find('.');
  std::string_view whole = s.substr(0, dot);
  std::string_view frac = dot == std::string_view::npos ? std::string_view() : s.substr(dot + 1);
  std::int64_t sec = 0;
  if (whole.empty()) {
    if (frac.empty()) return false;
  } else if (!ParseNumber(whole, sec) || sec < 0 || sec > 9'000'000'000) {
    return false;
  }
  std::int64_t sub = 0;
  for (std::size_t i = 0; i < frac.size(); ++i) {
    if (frac[i] < '0' || frac[i] > '9') return false;
    if (i < 9) sub = sub * 10 + (frac[i] - '0');
  }
  for (std::size_t i = frac.size(); i < 9; ++i) sub *= 10;
  ns = sec * 1'000'000'000 + sub;
  if (negative) ns = -ns;
  return true;
}

Expected<std::vector<TimedPose>> ParseTumTrajectory(std::string_view text,
                                                    std::string_view source) {
  std::vector<TimedPose> out;
  const auto lines = SplitLines(text);
  for (std::size_t li = 0; li < lines.size(); ++li) {
    const std::string_view line = Trim(lines[li]);
    if (line.empty() || line.front() == '#') continue;
    const auto tok = SplitWhitespace(line);
    if (tok.size() != 8) {
      return Unexpected(
          LineError(source, li + 1,
                    fmt::format("{} values, expected 8 (t tx ty tz qx qy qz qw)", tok.size())));
    }
    TimedPose p;
    if (!ParseSecondsToNs(tok[0], p.t_ns)) {
      return Unexpected(LineError(
          source, li + 1, fmt::format("timestamp '{}' is not a number of seconds", tok[0])));
    }
    double v[7];
    for (int k = 0; k < 7; ++k) {
      if (!ParseNumber(tok[static_cast<std::size_t>(k + 1)], v[k]) || !std::isfinite(v[k])) {
        return Unexpected(
            LineError(source, li + 1,
                      fmt::format("'{}' is not a number", tok[static_cast<std::size_t>(k + 1)])));
      }
    }
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (std::abs(q.norm() - 1.0) > 1e-2) {
      return Unexpected(
          LineError(source, li + 1, fmt::format("quaternion has norm {:.4f}, not 1", q.norm())));
    }
    p.T_world_cam = Transform3d::FromQuaternion(q, {v[0], v[1], v[2]});
    if (!out.empty() && p.t_ns < out.back().t_ns) {
      return Unexpected(LineError(source, li + 1,
                                  fmt::format("timestamp {} goes backwards (previous {})", tok[0],
                                              static_cast<double>(out.back().t_ns) * 1e-9)));
    }
    out.push_back(p);
  }
  return out;
}

Expected<std::vector<TimedPose>> ReadTumTrajectory(const std::filesystem::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(path, std::uint64_t{1} << 30));
  return ParseTumTrajectory(text, path.string());
}

std::string FormatTumTrajectory(const std::vector<TimedPose>& poses) {
  std::string out = "# timestamp tx ty tz qx qy qz qw (T_world_cam, written by telemesh)\n";
  for (const TimedPose& p : poses) {
    const Eigen::Quaterniond q = p.T_world_cam.Quaternion();
    const std::int64_t a = p.t_ns < 0 ? -p.t_ns : p.t_ns;
    out += fmt::format("{}{}.{:09d} {} {} {} {} {} {} {}\n", p.t_ns < 0 ? "-" : "",
                       a / 1'000'000'000, a % 1'000'000'000, p.T_world_cam.t.x(),
                       p.T_world_cam.t.y(), p.T_world_cam.t.z(), q.x(), q.y(), q.z(), q.w());
  }
  return out;
}

Status WriteTumTrajectory(const std::filesystem::path& path, const std::vector<TimedPose>& poses) {
  return WriteFileAtomic(path, std::string_view(FormatTumTrajectory(poses)));
}

std::optional<Transform3d> InterpolatePose(const std::vector<TimedPose>& poses, std::int64_t t_ns,
                                           std::int64_t max_gap_ns) {
  if (poses.empty() || t_ns < poses.front().t_ns || t_ns > poses.back().t_ns) return std::nullopt;
  auto it = std::lower_bound(poses.begin(), poses.end(), t_ns,
                             [](const TimedPose& p, std::int64_t t) { return p.t_ns < t; });
  if (it->t_ns == t_ns) return it->T_world_cam;
  const TimedPose& b = *it;
  const TimedPose& a = *(it - 1);
  if (b.t_ns - a.t_ns > max_gap_ns) return std::nullopt;
  const double alpha = static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
  const Eigen::Quaterniond q = a.T_world_cam.Quaternion().slerp(alpha, b.T_world_cam.Quaternion());
  return Transform3d::FromQuaternion(q, (1 - alpha) * a.T_world_cam.t + alpha * b.T_world_cam.t);
}

Expected<std::vector<LogEntry>> ParseRedwoodLog(std::string_view text, std::string_view source) {
  std::vector<LogEntry> out;
  const auto lines = SplitLines(text);
  std::size_t li = 0;
  auto next_nonempty = [&]() -> std::optional<std::size_t> {
    while (li < lines.size() && Trim(lines[li]).empty()) ++li;
    if (li >= lines.size()) return std::nullopt;
    return li++;
  };
  while (true) {
    const auto head = next_nonempty();
    if (!head) break;
    const auto t = SplitWhitespace(Trim(lines[*head]));
    LogEntry e;
    if (t.size() != 3 || !ParseNumber(t[0], e.i) || !ParseNumber(t[1], e.j) ||
        !ParseNumber(t[2], e.n)) {
      return Unexpected(LineError(source, *head + 1, "expected an entry header 'i j n'"));
    }
    Eigen::Matrix4d m;
    for (int r = 0; r < 4; ++r) {
      const auto row = next_nonempty();
      if (!row)
        return Unexpected(
            LineError(source, lines.size(),
                      fmt::format("entry {} {} ends before its 4x4 matrix (truncated)", e.i, e.j)));
      const auto v = SplitWhitespace(Trim(lines[*row]));
      if (v.size() != 4)
        return Unexpected(LineError(
            source, *row + 1, fmt::format("{} values in a matrix row, expected 4", v.size())));
      for (int c = 0; c < 4; ++c) {
        if (!ParseNumber(v[static_cast<std::size_t>(c)], m(r, c)) || !std::isfinite(m(r, c))) {
          return Unexpected(
              LineError(source, *row + 1,
                        fmt::format("'{}' is not a number", v[static_cast<std::size_t>(c)])));
        }
      }
      if (r == 3) {
        TELEMESH_ASSIGN_OR_RETURN(e.T, CheckedMatrix(m, source, *row + 1));
      }
    }
    out.push_back(e);
  }
  return out;
}

Expected<std::vector<LogEntry>> ReadRedwoodLog(const std::filesystem::path& path) {
  TELEMESH_ASSIGN_OR_RETURN(std::string text, ReadFileText(path, std::uint64_t{1} << 30));
  return ParseRedwoodLog(text, path.string());
}

Expected<std::vector<Transform3d>> ParseKittiPoses(std::string_view text, std::string_view source) {
  std::vector<Transform3d> out;
  const auto lines = SplitLines(text);
  for (std::size_t li = 0; li < lines.size(); ++li) {
    const std::string_view line = Trim(lines[li]);
    if (line.empty() || line.front() == '#') continue;
    const auto v = SplitWhitespace(line);
    if (v.size() != 12)
      return Unexpected(LineError(source, li + 1,
                                  fmt::format("{} values, expected 12 (3x4 row-major)", v.size())));
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    for (int k = 0; k < 12; ++k) {
      if (!ParseNumber(v[static_cast<std::size_t>(k)], m(k / 4, k % 4)) ||
          !std::isfinite(m(k / 4, k % 4))) {
        return Unexpected(LineError(
            source, li + 1, fmt::format("'{}' is not a number", v[static_cast<std::size_t>(k)])));
      }
    }
    TELEMESH_ASSIGN_OR_RETURN(Transform3d T, CheckedMatrix(m, source, li + 1));
    out.push_back(T);
  }
  return out;
}

}  // namespace telemesh::io
