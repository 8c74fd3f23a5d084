telemesh_add_stage(core
  SOURCES alignment.cpp bvh.cpp camera.cpp error.cpp frame.cpp geometry.cpp image.cpp parallel.cpp raster.cpp
          transform.cpp
  PUBLIC_LIBS Eigen3::Eigen TBB::tbb fmt::fmt)
