# omla_sim: the MuJoCo tabletop suites (headless OSMesa rendering), scripted expert, LIBERO-layout
# HDF5 demo recording (written through record/libero_file.h) and the closed-loop env. No libtorch here: the stage must compile fast.
find_library(MUJOCO_LIB mujoco REQUIRED)
find_path(MUJOCO_INCLUDE_DIR mujoco/mujoco.h REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)

add_library(omla_sim
  shapes.cpp
  suite.cpp
  model_xml.cpp
  render.cpp
  env.cpp
  expert.cpp
  episode.cpp
  libero_writer.cpp
  recorder.cpp
  contact_sheet.cpp
  bag_export.cpp
)
target_include_directories(omla_sim PUBLIC ${MUJOCO_INCLUDE_DIR})
target_include_directories(omla_sim PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(omla_sim
  PUBLIC omla_core ${MUJOCO_LIB}
  PRIVATE omla_record PkgConfig::OSMESA opencv_core opencv_imgproc opencv_imgcodecs)
