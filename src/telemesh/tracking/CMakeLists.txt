telemesh_add_stage(tracking SOURCES keyframes.cpp model_view.cpp rgbd_tracker.cpp DEPENDS core
                       preprocess registration)
