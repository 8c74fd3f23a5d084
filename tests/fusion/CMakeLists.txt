telemesh_add_test(fusion_test SOURCES tsdf_volume_test.cpp frame_tsdf_test.cpp point_volume_test.cpp LIBS telemesh::fusion telemesh::meshing)
