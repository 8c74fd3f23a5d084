telemesh_add_stage(meshing SOURCES marching_cubes.cpp block_mesh_store.cpp cleanup.cpp organized.cpp stitch.cpp DEPENDS core fusion PRIVATE_LIBS meshoptimizer::meshoptimizer)
