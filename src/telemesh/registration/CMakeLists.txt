telemesh_add_stage(registration SOURCES icp.cpp multi_view.cpp rig_calibration.cpp DEPENDS core preprocess)
