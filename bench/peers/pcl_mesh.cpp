// PCL peer for `telemesh bench telepresence --peers` (built only where PCL is found; scripts/setup
// --peers installs libpcl-dev). Reads the camera list telemesh writes
// (bench/peers/open3d_capture.py documents it: one line per camera of a frame set, the masked depth
// telemesh's pipeline fused, the undistorted intrinsics and camera-to-world) and meshes every frame
// set with PCL 1.13:
//
//   --method ofm    OrganizedFastMesh on each camera's organized cloud (masked pixels NaN), the
//                   cameras' meshes merged in the world frame: telemesh's `organized` method.
//   --method hoppe  MarchingCubesHoppe on a subsample of the cameras' points (at most --points),
//                   normals from PCL's k-nearest-neighbour NormalEstimation oriented to each
//                   camera, cropped to the robust box telemesh's pipeline uses, a grid of --voxel
//                   cells over that box: telemesh's `hoppe`.
//
// fuse_ms per set: ofm: back-projection into a reused cloud, triangulation and the world merge;
// hoppe: subsampling and normals. mesh_ms: hoppe: marching cubes (0 for ofm). Sets after the
// --time-limit is spent are skipped (at least one runs). Prints one JSON object on stdout; writes
// the meshes of --save-sets as DIR/set_<n>.ply.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <pcl/common/common.h>
#include <pcl/features/normal_3d.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/surface/marching_cubes_hoppe.h>
#include <pcl/surface/organized_fast_mesh.h>

#include <nlohmann/json.hpp>

#include "telemesh/core/geometry.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/ply.hpp"

namespace {

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

struct Camera {
  std::string path;
  float fx = 0, fy = 0, cx = 0, cy = 0, units_per_m = 1000;
  int width = 0, height = 0;
  Eigen::Matrix4f T = Eigen::Matrix4f::Identity();  // camera to world
  telemesh::Image<std::uint16_t> depth;
};

struct Options {
  std::string list, method, mesh_dir;
  float voxel = 0.01f, angle_deg = 10.0f, time_limit_s = 60.0f, box_margin_m = 0.15f;
  std::size_t points = 20000;
  int warmup = 3, knn = 12;
  std::set<int> sets, save;
};

int Usage(const std::string& why) {
  std::fprintf(
      stderr,
      "pcl_mesh: %s\nusage: telemesh_pcl_mesh --list LIST --method ofm|hoppe [--voxel 0.01] "
      "[--points 20000] [--knn 12] [--angle-deg 10] [--time-limit 60] [--box-margin 0.15] "
      "[--warmup 3] "
      "[--sets a,b] [--save-sets a,b --mesh-dir DIR]\n",
      why.c_str());
  return 2;
}

std::set<int> ParseSets(const std::string& s) {
  std::set<int> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) out.insert(std::stoi(item));
  }
  return out;
}

// The list's frame sets in order, each its cameras, depth loaded.
bool ReadList(const std::string& path, std::map<int, std::vector<Camera>>& sets) {
  std::ifstream in(path);
  if (!in) {
    std::fprintf(stderr, "pcl_mesh: %s: cannot open\n", path.c_str());
    return false;
  }
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream f(line);
    int set = 0, cam = 0;
    Camera c;
    f >> set >> cam >> c.path >> c.fx >> c.fy >> c.cx >> c.cy >> c.width >> c.height >>
        c.units_per_m;
    for (int i = 0; i < 16; ++i) f >> c.T(i / 4, i % 4);
    if (!f) {
      std::fprintf(stderr, "pcl_mesh: %s:%d: expected 26 fields\n", path.c_str(), n);
      return false;
    }
    auto depth = telemesh::io::ReadDepthPng(c.path);
    if (!depth) {
      std::fprintf(stderr, "pcl_mesh: %s\n", depth.error().message.c_str());
      return false;
    }
    c.depth = std::move(*depth);
    if (c.depth.width() != c.width || c.depth.height() != c.height) {
      std::fprintf(stderr, "pcl_mesh: %s: %dx%d, the list says %dx%d\n", c.path.c_str(),
                   c.depth.width(), c.depth.height(), c.width, c.height);
      return false;
    }
    sets[set].push_back(std::move(c));
  }
  return true;
}

struct SetResult {
  double fuse_ms = 0, mesh_ms = 0;
  std::size_t points = 0, full_points = 0, grid_cells = 0;
  telemesh::TriangleMesh mesh;
};

class OrganizedPeer {
 public:
  explicit OrganizedPeer(const Options& o) : cloud_(new pcl::PointCloud<pcl::PointXYZ>) {
    ofm_.setTrianglePixelSize(1);
    ofm_.setTriangulationType(pcl::OrganizedFastMesh<pcl::PointXYZ>::TRIANGLE_ADAPTIVE_CUT);
    ofm_.setAngleTolerance(o.angle_deg * static_cast<float>(M_PI) / 180.0f);  // shadow test
  }

  void Run(const std::vector<Camera>& cams, SetResult& r) {
    const auto t0 = Clock::now();
    r.mesh.Clear();
    for (const Camera& c : cams) {
      cloud_->resize(static_cast<std::size_t>(c.width) * static_cast<std::size_t>(c.height));
      cloud_->width = static_cast<std::uint32_t>(c.width);
      cloud_->height = static_cast<std::uint32_t>(c.height);
      cloud_->is_dense = false;
      const float nan = std::numeric_limits<float>::quiet_NaN();
      for (int y = 0; y < c.height; ++y) {
        for (int x = 0; x < c.width; ++x) {
          pcl::PointXYZ& p = (*cloud_)[static_cast<std::size_t>(y * c.width + x)];
          const std::uint16_t d = c.depth(x, y);
          if (d == 0) {
            p.x = p.y = p.z = nan;
            continue;
          }
          p.z = static_cast<float>(d) / c.units_per_m;
          p.x = (static_cast<float>(x) - c.cx) * p.z / c.fx;
          p.y = (static_cast<float>(y) - c.cy) * p.z / c.fy;
        }
      }
      ofm_.setInputCloud(cloud_);
      polygons_.clear();
      ofm_.reconstruct(polygons_);
      // Keep the vertices the triangles use, in the world frame.
      index_.assign(cloud_->size(), -1);
      for (const pcl::Vertices& v : polygons_) {
        if (v.vertices.size() != 3) continue;
        telemesh::Triangle t{};
        for (int k = 0; k < 3; ++k) {
          const auto i = static_cast<std::size_t>(v.vertices[static_cast<std::size_t>(k)]);
          if (index_[i] < 0) {
            index_[i] = static_cast<std::int64_t>(r.mesh.positions.size());
            r.mesh.positions.push_back((c.T * (*cloud_)[i].getVector4fMap()).head<3>());
          }
          t[static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(index_[i]);
        }
        r.mesh.triangles.push_back(t);
      }
    }
    r.fuse_ms = Ms(t0, Clock::now());
  }

 private:
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud_;
  pcl::OrganizedFastMesh<pcl::PointXYZ> ofm_;
  std::vector<pcl::Vertices> polygons_;
  std::vector<std::int64_t> index_;
};

class HoppePeer {
 public:
  explicit HoppePeer(const Options& o) : o_(o) {}

  void Run(const std::vector<Camera>& cams, SetResult& r) {
    const auto t0 = Clock::now();
    std::size_t valid = 0;
    for (const Camera& c : cams) {
      for (std::uint16_t d : c.depth.pixels()) valid += d != 0;
    }
    r.full_points = valid;
    const std::size_t stride = std::max<std::size_t>(1, (valid + o_.points - 1) / o_.points);
    pcl::PointCloud<pcl::PointNormal>::Ptr all(new pcl::PointCloud<pcl::PointNormal>);
    std::size_t seen = 0;
    for (const Camera& c : cams) {
      pcl::PointCloud<pcl::PointXYZ>::Ptr pts(new pcl::PointCloud<pcl::PointXYZ>);
      for (int y = 0; y < c.height; ++y) {
        for (int x = 0; x < c.width; ++x) {
          const std::uint16_t d = c.depth(x, y);
          if (d == 0 || seen++ % stride != 0) continue;
          const float z = static_cast<float>(d) / c.units_per_m;
          pts->push_back({(static_cast<float>(x) - c.cx) * z / c.fx,
                          (static_cast<float>(y) - c.cy) * z / c.fy, z});
        }
      }
      if (pts->size() < static_cast<std::size_t>(o_.knn)) continue;
      pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
      pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
      ne.setSearchMethod(tree);
      ne.setInputCloud(pts);
      ne.setKSearch(o_.knn);
      ne.setViewPoint(0, 0, 0);  // the camera: normals face it
      pcl::PointCloud<pcl::Normal> normals;
      ne.compute(normals);
      const Eigen::Matrix3f R = c.T.topLeftCorner<3, 3>();
      const Eigen::Vector3f t = c.T.topRightCorner<3, 1>();
      for (std::size_t i = 0; i < pts->size(); ++i) {
        const Eigen::Vector3f n = normals[i].getNormalVector3fMap();
        if (!n.allFinite()) continue;
        pcl::PointNormal q;
        q.getVector3fMap() = R * (*pts)[i].getVector3fMap() + t;
        q.getNormalVector3fMap() = R * n;
        all->push_back(q);
      }
    }
    CropToRobustBox(*all);
    r.points = all->size();
    const auto t1 = Clock::now();
    r.fuse_ms = Ms(t0, t1);
    r.mesh.Clear();
    if (all->size() < 100) return;
    Eigen::Vector4f lo, hi;
    pcl::getMinMax3D(*all, lo, hi);
    const Eigen::Vector3f extent = (hi - lo).head<3>();
    pcl::MarchingCubesHoppe<pcl::PointNormal> mc;
    pcl::search::KdTree<pcl::PointNormal>::Ptr tree(new pcl::search::KdTree<pcl::PointNormal>);
    mc.setSearchMethod(tree);
    mc.setInputCloud(all);
    mc.setIsoLevel(0.0f);
    const auto cells = [&](int a) {
      return std::max(2, static_cast<int>(std::ceil(extent[a] / o_.voxel)) + 2);
    };
    mc.setGridResolution(cells(0), cells(1), cells(2));
    r.grid_cells = static_cast<std::size_t>(cells(0)) * static_cast<std::size_t>(cells(1)) *
                   static_cast<std::size_t>(cells(2));
    mc.setPercentageExtendGrid(2.0f * o_.voxel / std::max(extent.maxCoeff(), 1e-3f));
    mc.setDistanceIgnore(3.0f * o_.voxel);  // the field only near the points (as telemesh's band)
    pcl::PointCloud<pcl::PointNormal> verts;
    std::vector<pcl::Vertices> polys;
    mc.reconstruct(verts, polys);
    r.mesh_ms = Ms(t1, Clock::now());
    for (const pcl::PointNormal& p : verts) r.mesh.positions.push_back(p.getVector3fMap());
    for (const pcl::Vertices& v : polys) {
      if (v.vertices.size() == 3) {
        r.mesh.triangles.push_back({static_cast<std::uint32_t>(v.vertices[0]),
                                    static_cast<std::uint32_t>(v.vertices[1]),
                                    static_cast<std::uint32_t>(v.vertices[2])});
      }
    }
  }

  // As telemesh's pipeline does before its hoppe volume: drop points outside the 1st to 99th
  // percentile box per axis grown by --box-margin (mask pixels on a silhouette that carry the
  // background's depth would otherwise make the grid metres deep).
  void CropToRobustBox(pcl::PointCloud<pcl::PointNormal>& cloud) {
    if (o_.box_margin_m < 0 || cloud.size() < 100) return;
    const std::size_t step = std::max<std::size_t>(1, cloud.size() / 4096);
    Eigen::Vector3f lo, hi;
    for (int a = 0; a < 3; ++a) {
      axis_.clear();
      for (std::size_t i = 0; i < cloud.size(); i += step) axis_.push_back(cloud[i].data[a]);
      const std::size_t n = axis_.size(), i_lo = n / 100, i_hi = n - 1 - n / 100;
      std::nth_element(axis_.begin(), axis_.begin() + static_cast<std::ptrdiff_t>(i_lo),
                       axis_.end());
      lo[a] = axis_[i_lo] - o_.box_margin_m;
      std::nth_element(axis_.begin(), axis_.begin() + static_cast<std::ptrdiff_t>(i_hi),
                       axis_.end());
      hi[a] = axis_[i_hi] + o_.box_margin_m;
    }
    std::size_t kept = 0;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      const Eigen::Vector3f p = cloud[i].getVector3fMap();
      if ((p.array() < lo.array()).any() || (p.array() > hi.array()).any()) continue;
      cloud[kept++] = cloud[i];
    }
    cloud.resize(kept);
  }

 private:
  const Options& o_;
  std::vector<float> axis_;
};

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) return Usage(a + " needs a value");
    const std::string v = argv[++i];
    try {
      if (a == "--list")
        o.list = v;
      else if (a == "--method")
        o.method = v;
      else if (a == "--mesh-dir")
        o.mesh_dir = v;
      else if (a == "--voxel")
        o.voxel = std::stof(v);
      else if (a == "--angle-deg")
        o.angle_deg = std::stof(v);
      else if (a == "--time-limit")
        o.time_limit_s = std::stof(v);
      else if (a == "--points")
        o.points = std::stoul(v);
      else if (a == "--knn")
        o.knn = std::stoi(v);
      else if (a == "--warmup")
        o.warmup = std::stoi(v);
      else if (a == "--sets")
        o.sets = ParseSets(v);
      else if (a == "--save-sets")
        o.save = ParseSets(v);
      else
        return Usage("unknown option " + a);
    } catch (const std::exception&) {
      return Usage(a + ": bad value '" + v + "'");
    }
  }
  if (o.list.empty() || (o.method != "ofm" && o.method != "hoppe")) {
    return Usage("--list and --method ofm|hoppe are required");
  }
  if (!o.save.empty() && o.mesh_dir.empty()) return Usage("--save-sets needs --mesh-dir");
  if (!(o.voxel > 0) || o.points == 0 || o.knn < 3) return Usage("bad --voxel, --points or --knn");

  std::map<int, std::vector<Camera>> sets;
  if (!ReadList(o.list, sets)) return 1;
  if (!o.sets.empty()) std::erase_if(sets, [&](const auto& s) { return !o.sets.count(s.first); });

  OrganizedPeer ofm(o);
  HoppePeer hoppe(o);
  SetResult r;
  const auto run = [&](const std::vector<Camera>& cams) {
    if (o.method == "ofm") {
      ofm.Run(cams, r);
    } else {
      hoppe.Run(cams, r);
    }
  };
  int warm = 0;
  for (const auto& [n, cams] : sets) {
    if (warm++ >= o.warmup) break;
    run(cams);
  }
  nlohmann::json out = {{"method", o.method}, {"voxel", o.voxel}};
  std::vector<int> done;
  std::vector<double> fuse_ms, mesh_ms, triangles, points, full_points, grid_cells;
  nlohmann::json meshes = nlohmann::json::object();
  const auto start = Clock::now();
  for (const auto& [n, cams] : sets) {
    if (!done.empty() && Ms(start, Clock::now()) > 1000.0 * o.time_limit_s) break;
    run(cams);
    done.push_back(n);
    fuse_ms.push_back(r.fuse_ms);
    mesh_ms.push_back(r.mesh_ms);
    triangles.push_back(static_cast<double>(r.mesh.num_triangles()));
    points.push_back(static_cast<double>(r.points));
    full_points.push_back(static_cast<double>(r.full_points));
    grid_cells.push_back(static_cast<double>(r.grid_cells));
    if (o.save.count(n)) {
      const std::string path = o.mesh_dir + "/set_" + std::to_string(n) + ".ply";
      if (auto st = telemesh::io::WritePly(path, r.mesh); !st) {
        std::fprintf(stderr, "pcl_mesh: %s\n", st.error().message.c_str());
        return 1;
      }
      meshes[std::to_string(n)] = path;
    }
  }
  out["sets"] = done;
  out["sets_skipped"] = sets.size() - done.size();
  out["fuse_ms"] = fuse_ms;
  out["mesh_ms"] = mesh_ms;
  out["triangles"] = triangles;
  out["meshes"] = meshes;
  if (o.method == "hoppe") {
    out["points"] = points;
    out["full_points"] = full_points;
    out["grid_cells"] = grid_cells;
    out["time_limit_s"] = o.time_limit_s;
  }
  std::printf("%s\n", out.dump().c_str());
  return 0;
}
