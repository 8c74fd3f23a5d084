telemesh_add_test(meshing_test SOURCES marching_cubes_test.cpp block_mesh_store_test.cpp cleanup_test.cpp organized_test.cpp stitch_test.cpp LIBS telemesh::meshing)
