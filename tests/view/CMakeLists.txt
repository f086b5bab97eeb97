find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
omla_add_test(view_test SOURCES dataset_viewer_test.cpp viewer_page_test.cpp LIBS omla_view omla_ingest opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio)
target_include_directories(view_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# the simulator case records demos, ingests them and caches features through the omla binary
add_dependencies(view_test omla)
