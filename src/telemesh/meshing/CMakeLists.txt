telemesh_add_stage(meshing SOURCES marching_cubes.cpp DEPENDS core fusion)
