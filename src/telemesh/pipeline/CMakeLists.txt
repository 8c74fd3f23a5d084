telemesh_add_stage(pipeline SOURCES capture.cpp DEPENDS core fusion meshing)
