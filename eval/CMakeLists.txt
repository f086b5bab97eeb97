find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
add_library(omla_eval
  continual.cpp
  experiment.cpp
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
target_link_libraries(omla_eval PUBLIC omla_train omla_ingest omla_features omla_model omla_sim omla_formats PRIVATE ${OpenCV_LIBS})
target_include_directories(omla_eval SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_precompile_headers(omla_eval REUSE_FROM omla_model)
