telemesh_add_stage(fusion SOURCES tsdf_kernel.cpp tsdf_volume.cpp raycast.cpp frame_tsdf.cpp point_volume.cpp DEPENDS core)
