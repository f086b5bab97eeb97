# view: `omla view`, a static HTML viewer of a store (videos through OpenCV's VideoWriter, anchors through index/)
if(NOT TARGET omla_index)
  message(FATAL_ERROR "view/ shows anchors through omla_index (index/): leave index out of OMLA_SKIP_STAGES, or skip view too")
endif()
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
add_library(omla_view
  dataset_viewer.cpp
  viewer_page.cpp
)
target_include_directories(omla_view SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(omla_view PUBLIC omla_formats omla_index omla_cache_reader nlohmann_json::nlohmann_json
                      PRIVATE opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio)
