telemesh_add_stage(fusion SOURCES tsdf_volume.cpp point_volume.cpp DEPENDS core)
