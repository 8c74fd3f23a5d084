telemesh_add_stage(registration SOURCES ball_target.cpp icp.cpp multi_view.cpp rig_calibration.cpp DEPENDS core preprocess)
