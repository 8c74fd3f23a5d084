#!/usr/bin/env bash
# telemesh info on every RGB-D dataset in ../shared/data: frame counts, intrinsics, depth scale and depth ranges
# as their SOURCE.md files state them. Skips, visibly, when the data is absent.
set -u
bin=$1 src=$2
source "$(dirname "$0")/lib.sh"
data=${TELEMESH_DATA:-$src/../shared/data}
[[ -d "$data" ]] || { echo "skip ../shared/data not found: no dataset was checked"; finish; }

# check NAME PATH PYTHON-CONDITION-ON-j
check() {
  local name=$1 path=$2 cond=$3
  if [[ ! -e "$data/$path" ]]; then echo "skip $name: $path not found"; return; fi
  local out
  out=$("$bin" -q info "$data/$path" --json --depth-frames 100 2>&1)
  if python3 -c "import json,sys; j=json.load(sys.stdin); r=j.get('depth_range',{}); k=j.get('intrinsics',{}); sys.exit(0 if ($cond) else 1)" <<<"$out"; then
    pass "$name: as SOURCE.md states"
  else
    fail "$name: $(head -c 800 <<<"$out")"
  fi
}

# 500 frames, 640x480, fx = fy = 585, cx 320, cy 240, mm, max about 3.5 m, poses.
check 7scenes 7scenes_redkitchen_tsdf500 \
  "j['format'] == '7scenes' and j['frames'] == 500 and j['frames_with_ground_truth'] == 500 and k == {'width': 640, 'height': 480, 'fx': 585.0, 'fy': 585.0, 'cx': 320.0, 'cy': 240.0} and j['depth_scale'] == 1000 and 3.3 < r['max_m'] < 3.7 and r['min_m'] > 0.3"
# 100 frames with masks and poses, fx = fy = 525, cx 320, cy 240, mm, about 0.8-2.9 m.
check uva_kinect_person_360 uva_kinect_person_360 \
  "j['format'] == 'opencv-xml' and j['frames'] == 100 and j['has_masks'] and j['frames_with_ground_truth'] == 100 and k['fx'] == 525 and k['cx'] == 320 and k['cy'] == 240 and r['max_m'] < 2.95 and 0.7 < r['p01_m'] < 0.9"
# 5 frames, mm, about 0.95-2.7 m, 87 % valid, trajectory.log; PrimeSense intrinsics.
check open3d_testdata_rgbd open3d_testdata_rgbd \
  "j['format'] == 'redwood' and j['frames'] == 5 and j['frames_with_ground_truth'] == 5 and j['depth_scale'] == 1000 and 0.9 < r['min_m'] < 1.0 and 2.6 < r['max_m'] < 2.8 and abs(r['valid_fraction'] - 0.87) < 0.02"
# 5 frames, scale 5000, 100 % valid and noise-free, poses; ICL-NUIM intrinsics (fy stated as -480).
check slambook2_icl_livingroom5 slambook2_icl_livingroom5 \
  "j['format'] == 'icl-nuim' and j['frames'] == 5 and j['frames_with_ground_truth'] == 5 and j['depth_scale'] == 5000 and r['valid_fraction'] == 1.0 and k['fx'] == 481.2 and j['stated_intrinsics']['fy'] == -480"
# One capture, depth 640x576 NFOV unbinned, 165-3690 mm, 76 % valid, colour 1280x720.
if "$bin" --version | grep -q azure-kinect-mkv; then
  check azure_kinect_1frame_pyk4a azure_kinect_1frame_pyk4a/recording.mkv \
    "j['format'] == 'azure-kinect-mkv' and j['frames'] == 1 and j['has_color'] and (k['width'], k['height']) == (640, 576) and (j['sensors'][0]['color']['width'], j['sensors'][0]['color']['height']) == (1280, 720) and abs(r['min_m'] - 0.165) < 1e-9 and abs(r['max_m'] - 3.690) < 1e-9 and abs(r['valid_fraction'] - 0.76) < 0.01"
else
  echo "skip azure_kinect_1frame_pyk4a: built without FFmpeg"
fi

# Point clouds and meshes: counts as SOURCE.md states them. check_item FOLDER FILE POINTS [TRIANGLES]
check_item() {
  local folder=$1 file=$2 points=$3 tris=${4:-}
  [[ -e "$data/$folder/$file" ]] || { echo "skip $folder/$file: not found"; return; }
  local out
  out=$("$bin" -q info "$data/$folder/$file" --json 2>&1)
  if python3 -c "import json,sys; j=json.load(sys.stdin); sys.exit(0 if j['points'] == $points and ('$tris' == '' or j['triangles'] == int('0$tris')) else 1)" <<<"$out"; then
    pass "$folder/$file: $points points${tris:+, $tris triangles}"
  else
    fail "$folder/$file: $(head -c 400 <<<"$out")"
  fi
}
check_item 3dmatch_redkitchen_fragment_pair cloud_bin_0.ply 258342
check_item hdl32e_scan_pair_fastgicp 251371071.pcd 69792
check_item pcl_organized_scenes milk_model.pcd 12575
check_item pcl_isprs_terrain_ground samp11-utm.pcd 38010
check_item reference_meshes stanford-bunny.obj 35947 69451
check_item reference_meshes spot.obj 2930 5856
nus=$(cd "$data/nuscenes_hdl32e_1frame" 2>/dev/null && ls *.pcd.bin 2>/dev/null | head -1)
[[ -n "$nus" ]] && check_item nuscenes_hdl32e_1frame "$nus" 34688 || echo "skip nuscenes: no .pcd.bin"
finish
