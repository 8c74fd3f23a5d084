telemesh_add_stage(tracking SOURCES keyframes.cpp model_view.cpp loop_closure.cpp pose_graph.cpp rgbd_tracker.cpp DEPENDS core
                       preprocess registration)
