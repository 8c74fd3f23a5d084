// Writes the seed corpora for the fuzzers with telemesh's own writers (never copies of shared
// data):
//   fuzz_make_seeds OUT_DIR  ->
//   OUT_DIR/{ply,pcd,png_depth,depth_zstd,tiff,pgm,rig_json,opencv_xml,trajectory,mesh_frame,
//            velodyne,lidar_codec,uplink}/...
#include <cmath>
#include <cstdio>
#include <string>

#include "telemesh/codec/frame.hpp"
#include "telemesh/codec/map_node.hpp"
#include "telemesh/fleet/lidar_codec.hpp"
#include "telemesh/fleet/uplink.hpp"
#include "telemesh/io/depth_zstd.hpp"
#include "telemesh/io/file.hpp"
#include "telemesh/io/gltf.hpp"
#include "telemesh/io/image_codec.hpp"
#include "telemesh/io/obj.hpp"
#include "telemesh/io/pcd.hpp"
#include "telemesh/io/ply.hpp"
#include "telemesh/io/rig_json.hpp"
#include "telemesh/io/trajectory.hpp"
#include "telemesh/io/velodyne.hpp"

using namespace telemesh;

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_make_seeds OUT_DIR\n");
    return 2;
  }
  const std::filesystem::path out = argv[1];
  bool ok = true;
  auto put = [&](const std::filesystem::path& p, const Expected<std::vector<std::uint8_t>>& bytes) {
    ok = ok && bytes && io::WriteFileAtomic(out / p, *bytes);
  };
  auto put_text = [&](const std::filesystem::path& p, const std::string& text) {
    ok = ok && io::WriteFileAtomic(out / p, std::string_view(text));
  };
  TriangleMesh m;
  for (int i = 0; i < 6; ++i) {
    m.positions.emplace_back(static_cast<float>(i), std::sin(static_cast<float>(i)), 1.0f);
    m.normals.emplace_back(0.0f, 0.0f, 1.0f);
    m.colors.push_back({static_cast<std::uint8_t>(i * 40), 10, 200});
    m.uvs.emplace_back(0.1f * static_cast<float>(i), 0.5f);
  }
  m.triangles = {{0, 1, 2}, {2, 3, 4}, {3, 4, 5}};
  put("ply/mesh.ply", io::EncodePly(m));
  PointCloud c;
  c.positions = m.positions;
  c.colors = m.colors;
  c.labels = {1, 2, 3, 4, 5, 6};
  put("ply/cloud.ply", io::EncodePly(c));
  put_text("ply/ascii.ply",
           "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty "
           "float z\n"
           "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 "
           "0\n3 0 1 2\n");
  io::PcdCloud pcd = io::ToPcd(c);
  pcd.intensity = {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f};
  put("pcd/ascii.pcd", io::EncodePcd(pcd, io::PcdEncoding::kAscii));
  put("pcd/binary.pcd", io::EncodePcd(pcd, io::PcdEncoding::kBinary));
  put("pcd/compressed.pcd", io::EncodePcd(pcd, io::PcdEncoding::kBinaryCompressed));
  pcd.width = 3;
  pcd.height = 2;
  put("pcd/organized.pcd", io::EncodePcd(pcd, io::PcdEncoding::kBinaryCompressed));
  Image<std::uint16_t> depth(8, 6);
  for (std::size_t i = 0; i < depth.size(); ++i)
    depth.data()[i] = static_cast<std::uint16_t>(500 + i * 13);
  put("png_depth/depth.png", io::EncodePng(depth.view(), 6));
  put("png_depth/gray8.png", io::EncodePng(Image<std::uint8_t>(4, 4, 7).view(), 1));
  put("depth_zstd/predicted.depth.zst", io::EncodeDepthZstd(depth.view(), 1000.0f));
  io::DepthZstdOptions plain;
  plain.predict = false;
  put("depth_zstd/plain.depth.zst", io::EncodeDepthZstd(depth.view(), 5000.0f, plain));
  {
    // One TIFF per codec and layout the reader handles, both byte orders, and a colour one.
    io::TiffWriteOptions t;
    t.compression = io::TiffCompression::kNone;
    put("tiff/strips_none_le.tif", io::EncodeTiff(depth.view(), t));
    t.compression = io::TiffCompression::kLzw;
    t.big_endian = true;
    put("tiff/strips_lzw_be.tif", io::EncodeTiff(depth.view(), t));
    t.compression = io::TiffCompression::kDeflate;
    t.tile_size = 16;
    put("tiff/tiles_deflate_be.tif", io::EncodeTiff(depth.view(), t));
    t.compression = io::TiffCompression::kPackBits;
    t.big_endian = false;
    t.tile_size = 0;
    t.rows_per_strip = 2;
    put("tiff/strips_packbits_le.tif", io::EncodeTiff(depth.view(), t));
    Image<Rgb8> rgb(5, 3, Rgb8{10, 200, 30});
    put("tiff/rgb_deflate.tif", io::EncodeTiff(rgb.view(), io::TiffWriteOptions{}));
    put("pgm/depth_p5.pgm", io::EncodePgm(depth.view(), 65535));
    put("pgm/depth_4095.pgm", io::EncodePgm(depth.view(), 4095));
    put("pgm/depth_p2.pgm", io::EncodePgm(depth.view(), 65535, true));
    put_text("pgm/comments.pgm", "P2\n# a comment\n3 2 # size\n1000\n1 2 3\n4 5 1000\n");
    put("pgm/color.ppm", io::EncodePpm(rgb.view()));
  }
  Rig rig;
  SensorCalibration s;
  s.name = "cam0";
  s.depth_camera.intrinsics = {640, 480, 525, 525, 319.5, 239.5};
  s.depth_camera.distortion.k1 = 0.1;
  s.color_camera = s.depth_camera;
  rig.sensors.push_back(s);
  s.name = "cam1";
  s.T_rig_depth =
      Transform3d::FromAxisAngle(Eigen::Vector3d::UnitY(), 3.14159, Eigen::Vector3d(0, 0, 3));
  rig.sensors.push_back(s);
  put_text("rig_json/rig.json", io::RigToJson(rig));
  put_text(
      "opencv_xml/camera.xml",
      "<?xml version=\"1.0\"?>\n<opencv_storage>\n<intrinsic type_id=\"opencv-matrix\">\n  "
      "<rows>3</rows>\n"
      "  <cols>3</cols>\n  <dt>f</dt>\n  <data>\n    525. 0. 320. 0. 525. 240. 0. 0. "
      "1.</data></intrinsic>\n"
      "<R type_id=\"opencv-matrix\">\n  <rows>3</rows>\n  <cols>3</cols>\n  <dt>f</dt>\n  <data>\n"
      "    1. 0. 0. 0. 1. 0. 0. 0. 1.</data></R>\n<t type_id=\"opencv-matrix\">\n  <rows>3</rows>\n"
      "  <cols>1</cols>\n  <dt>f</dt>\n  <data>\n    6.26666665e-001 6.26666665e-001 "
      "-1.25333369e-001</data></t>\n"
      "</opencv_storage>\n");
  std::vector<io::TimedPose> poses(3);
  for (int i = 0; i < 3; ++i) {
    poses[static_cast<std::size_t>(i)].t_ns = 1'000'000'000LL + i * 33'333'333LL;
    poses[static_cast<std::size_t>(i)].T_world_cam.t = Eigen::Vector3d(i, 0, 0);
  }
  put_text("trajectory/tum.txt", io::FormatTumTrajectory(poses));
  put_text("trajectory/redwood.log", "0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  put_text("trajectory/kitti.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n");
  ColorImage tex(4, 4, Rgb8{200, 100, 50});
  ColorImage photo(16, 8);
  for (std::size_t i = 0; i < photo.size(); ++i)
    photo.data()[i] = {static_cast<std::uint8_t>(i * 3), 40, static_cast<std::uint8_t>(255 - i)};
  put("jpeg/photo.jpg", io::EncodeJpeg(photo.view(), 80));
  put("glb/textured.glb", io::EncodeGlb(m, &tex));
  TriangleMesh pts = m;
  pts.triangles.clear();
  put("glb/points.glb", io::EncodeGlb(pts));
  ok = ok && io::WriteObj(out / "obj" / "mesh.obj", m);
  std::error_code ec;
  std::filesystem::create_directories(out / "azure_calibration", ec);
  put_text("azure_calibration/calibration.json",
           "{\"CalibrationInformation\": {\"Cameras\": [{\"Location\": "
           "\"CALIBRATION_CameraLocationD0\", "
           "\"Intrinsics\": {\"ModelParameters\": [0.51, 0.51, 0.49, 0.49, 1, 0.5, 0.1, 1.2, 0.7, "
           "0.2, 0, 0, 0, 0]}, "
           "\"Rt\": {\"Rotation\": [1,0,0,0,1,0,0,0,1], \"Translation\": [0,0,0]}}, {\"Location\": "
           "\"CALIBRATION_CameraLocationPV0\", \"Intrinsics\": {\"ModelParameters\": [0.5, 0.5, "
           "0.48, 0.64, 0.7, "
           "-2.8, 1.6, 0.6, -2.7, 1.5, 0, 0, 0, 0]}, \"Rt\": {\"Rotation\": [1,0,0,0,1,0,0,0,1], "
           "\"Translation\": "
           "[-0.032, 0, 0.004]}}]}}\n");
  // Mesh frames: each hardened geometry backend with vertex colours, and a views frame.
  {
    std::filesystem::create_directories(out / "mesh_frame", ec);
    TriangleMesh fm = m;
    fm.source_camera.assign(fm.num_vertices(), 0);
    codec::FrameEncoder enc;
    std::vector<std::uint8_t> frame;
    for (auto b : {codec::GeometryBackend::kMeshopt, codec::GeometryBackend::kRawLzf,
                   codec::GeometryBackend::kRawZlib}) {
      codec::FrameConfig config;
      config.geometry.backend = b;
      ok = ok && enc.Encode(fm, {}, {}, config, frame).has_value();
      put("mesh_frame/" + std::string(codec::GeometryBackendName(b)) + ".bin", frame);
    }
    codec::FrameConfig config;
    config.appearance = codec::Appearance::kViews;
    config.send_uvs = true;
    config.geometry.zstd_level = 3;
    const codec::TextureRegion regions[] = {{0, 0, 0, 8, 8}, {1, 8, 0, 8, 8}};
    ok = ok && enc.Encode(fm, photo.view(), regions, config, frame).has_value();
    put("mesh_frame/views.bin", frame);
  }
  // Velodyne: a short synthetic sweep as one raw packet and as a pcap capture of 3 packets.
  {
    io::LidarScan sweep;
    for (int step = 0; step < 30; ++step) {
      for (int ring = 0; ring < 32; ring += 3) {
        const float az = 12.0f * static_cast<float>(step);
        const float r = 5.0f + 0.1f * static_cast<float>(ring);
        const float el = (-30.67f + 1.333f * static_cast<float>(ring)) * 0.0174533f;
        const float a = az * 0.0174533f;
        sweep.cloud.positions.emplace_back(r * std::cos(el) * std::cos(a),
                                           r * std::cos(el) * std::sin(a), r * std::sin(el));
        sweep.ring.push_back(static_cast<std::uint8_t>(ring));
        sweep.azimuth_deg.push_back(az);
        sweep.intensity.push_back(static_cast<float>(ring * 8));
        sweep.time_s.push_back(static_cast<float>(
            step * io::kHdl32CycleS + io::Hdl32LaserOfRing(ring) * io::kHdl32LaserGapS));
      }
    }
    auto packets = io::EncodeHdl32Packets(sweep, 1.0);
    ok = ok && packets.has_value();
    if (packets) {
      put("velodyne/packet.bin",
          std::vector<std::uint8_t>(packets->begin(), packets->begin() + io::kHdl32PacketBytes));
      std::filesystem::create_directories(out / "velodyne", ec);
      io::Hdl32PcapWriter w;
      ok = ok && w.Open(out / "velodyne" / "sweep.pcap") && w.WriteRevolution(sweep, 1.0) &&
           w.Close();
    }
    // The same sweep through the Lidar codec (u8 and float intensity, with an exception), and in
    // an uplink frame with one small image.
    put("lidar_codec/sweep.tmlc", fleet::EncodeLidarScan(sweep));
    io::LidarScan odd = sweep;
    odd.intensity[0] = 0.5f;
    odd.cloud.labels.assign(odd.cloud.size(), 3);
    odd.cloud.positions.push_back(odd.cloud.positions[0] * 2.0f);
    odd.ring.push_back(odd.ring[0]);
    odd.azimuth_deg.push_back(odd.azimuth_deg[0]);
    odd.intensity.push_back(1.0f);
    odd.time_s.push_back(odd.time_s[0]);
    odd.cloud.labels.push_back(1);
    put("lidar_codec/exceptions.tmlc", fleet::EncodeLidarScan(odd));
    fleet::RobotFrame frame;
    frame.robot = 1;
    frame.seq = 7;
    frame.t_s = 0.7;
    frame.has_geo = true;
    frame.geo.lat_deg = 48.1;
    frame.geo.lon_deg = 11.5;
    frame.scan = sweep;
    fleet::RobotImage im;
    im.model.intrinsics = {16, 8, 20, 20, 7.5, 3.5};
    im.image = photo;
    frame.images.push_back(im);
    put("uplink/frame.bin", fleet::EncodeUplink(frame));
    frame.images.clear();
    frame.has_geo = false;
    put("uplink/no_images.bin", fleet::EncodeUplink(frame));
  }
  // Fleet map nodes: every part zlib-compressed, the same raw, a removed node; robots' state.
  {
    std::filesystem::create_directories(out / "map_node", ec);
    codec::MapNode node;
    node.ix = -2;
    node.iy = 5;
    node.node_version = 3;
    node.origin_z = 519.5;
    for (std::size_t i = 0; i < m.positions.size(); ++i) {
      const Eigen::Vector3f& p = m.positions[i];
      node.point_xyz.insert(node.point_xyz.end(), {p.x(), p.y(), p.z()});
      node.point_rgb.insert(node.point_rgb.end(), {m.colors[i].r, m.colors[i].g, m.colors[i].b});
      node.vertices.insert(node.vertices.end(), {p.x(), p.y(), p.z(), m.uvs[i].x(), m.uvs[i].y()});
    }
    for (const auto& t : m.triangles) node.indices.insert(node.indices.end(), {t[0], t[1], t[2]});
    auto jpeg = io::EncodeJpeg(photo.view(), 80);
    ok = ok && jpeg.has_value();
    if (jpeg) node.texture_jpeg = *jpeg;
    std::vector<std::uint8_t> bytes;
    ok = ok && codec::WriteMapNode(node, bytes).has_value();
    put("map_node/zlib.tmnd", bytes);
    ok = ok && codec::WriteMapNode(node, bytes, {.compress = false}).has_value();
    put("map_node/raw.tmnd", bytes);
    codec::MapNode removed;
    removed.removed = true;
    ok = ok && codec::WriteMapNode(removed, bytes).has_value();
    put("map_node/removed.tmnd", bytes);
    const codec::FleetRobotState robots[] = {{0, 1.5, 10, -4, 519, 0.5}, {2, 1.5, -30, 8, 521, 3}};
    ok = ok && codec::WriteFleetRobots(robots, bytes).has_value();
    put("map_node/robots.tmfr", bytes);
  }
  if (!ok) std::fprintf(stderr, "fuzz_make_seeds: a writer failed\n");
  return ok ? 0 : 1;
}
