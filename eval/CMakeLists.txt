find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
add_library(omla_eval
  continual.cpp
  metrics.cpp
  offline.cpp
  plots.cpp
  policy_inputs.cpp
  policy_step.cpp
  report.cpp
  representations.cpp
  rollout.cpp
  tsne.cpp
)
# eval only evaluates: it reads stores, policies and run folders (core/run_layout.h), never ingest, the sim recorder,
# train or features (tests/eval/CMakeLists.txt checks its includes); pipeline/ runs the stages together
target_link_libraries(omla_eval PUBLIC omla_model omla_sim omla_formats omla_core PRIVATE ${OpenCV_LIBS})
target_include_directories(omla_eval SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_precompile_headers(omla_eval REUSE_FROM omla_model)
