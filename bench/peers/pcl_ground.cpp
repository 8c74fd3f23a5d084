// PCL peer for `telemesh bench fleet --peers` (built only where PCL is found): ground segmentation
// by PCL 1.13's ProgressiveMorphologicalFilter (Zhang et al. 2003) on the clouds telemesh wrote.
//
//   telemesh_pcl_ground --list FILE --out DIR [--max-window M] [--slope S] [--initial-distance D]
//                       [--max-distance D] [--cell C]
//
// FILE holds one PCD path a line (x y z, z up). For the k-th cloud the peer writes DIR/k.labels:
// one byte per point, 1 ground, 0 not. segment_ms per cloud is the filter's extract() alone (the
// file read is not timed). Prints one JSON object on stdout: {"segment_ms": [...], "points":
// [...]}.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <pcl/filters/morphological_filter.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/segmentation/progressive_morphological_filter.h>

#include <nlohmann/json.hpp>

namespace {

struct Options {
  std::string list, out;
  int max_window = 16;
  float slope = 0.3f, initial_distance = 0.15f, max_distance = 2.0f, cell = 1.0f;
};

bool Parse(int argc, char** argv, Options& o) {
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--list") {
      o.list = v;
    } else if (k == "--out") {
      o.out = v;
    } else if (k == "--max-window") {
      o.max_window = std::atoi(v.c_str());
    } else if (k == "--slope") {
      o.slope = std::strtof(v.c_str(), nullptr);
    } else if (k == "--initial-distance") {
      o.initial_distance = std::strtof(v.c_str(), nullptr);
    } else if (k == "--max-distance") {
      o.max_distance = std::strtof(v.c_str(), nullptr);
    } else if (k == "--cell") {
      o.cell = std::strtof(v.c_str(), nullptr);
    } else {
      std::fprintf(stderr, "telemesh_pcl_ground: unknown option '%s'\n", k.c_str());
      return false;
    }
  }
  if (o.list.empty() || o.out.empty()) {
    std::fprintf(stderr, "telemesh_pcl_ground: --list and --out are required\n");
    return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (!Parse(argc, argv, o)) return 2;
  std::ifstream list(o.list);
  if (!list) {
    std::fprintf(stderr, "telemesh_pcl_ground: cannot open list %s\n", o.list.c_str());
    return 1;
  }
  nlohmann::json out = {{"segment_ms", nlohmann::json::array()},
                        {"points", nlohmann::json::array()}};
  std::string path;
  int k = 0;
  while (std::getline(list, path)) {
    if (path.empty()) continue;
    pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
    if (pcl::io::loadPCDFile<pcl::PointXYZ>(path, *cloud) != 0) {
      std::fprintf(stderr, "telemesh_pcl_ground: cannot read %s\n", path.c_str());
      return 1;
    }
    pcl::ProgressiveMorphologicalFilter<pcl::PointXYZ> pmf;
    pmf.setInputCloud(cloud);
    pmf.setMaxWindowSize(o.max_window);
    pmf.setSlope(o.slope);
    pmf.setInitialDistance(o.initial_distance);
    pmf.setMaxDistance(o.max_distance);
    pmf.setCellSize(o.cell);
    pcl::Indices ground;
    const auto t0 = std::chrono::steady_clock::now();
    pmf.extract(ground);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::vector<unsigned char> labels(cloud->size(), 0);
    for (const auto i : ground) labels[static_cast<std::size_t>(i)] = 1;
    const std::string label_path = o.out + "/" + std::to_string(k) + ".labels";
    std::ofstream f(label_path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(labels.data()),
            static_cast<std::streamsize>(labels.size()));
    if (!f) {
      std::fprintf(stderr, "telemesh_pcl_ground: cannot write %s\n", label_path.c_str());
      return 1;
    }
    out["segment_ms"].push_back(ms);
    out["points"].push_back(cloud->size());
    std::fprintf(stderr, "telemesh_pcl_ground: %s: %zu of %zu ground, %.1f ms\n", path.c_str(),
                 ground.size(), cloud->size(), ms);
    ++k;
  }
  std::cout << out.dump() << "\n";
  return 0;
}
