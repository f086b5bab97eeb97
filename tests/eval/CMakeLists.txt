omla_add_test(eval_test SOURCES continual_test.cpp metrics_test.cpp offline_test.cpp plots_test.cpp policy_inputs_test.cpp policy_step_test.cpp report_test.cpp representations_test.cpp rollout_test.cpp tsne_test.cpp LIBS omla_eval omla_train omla_ingest omla_features)
target_precompile_headers(eval_test REUSE_FROM omla_model)
# report_test screenshots report.html with headless Chromium where installed (tests/screenshot_util.h)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
target_include_directories(eval_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(eval_test PRIVATE opencv_core opencv_imgproc opencv_imgcodecs)
# eval only evaluates: no ingest, sim recorder, train or features header (pipeline/ is the stage that runs them)
add_test(NAME EvalIncludes.NoIngestRecorderTrainOrFeatures
         COMMAND ${CMAKE_COMMAND} -DSTAGE_DIR=${CMAKE_SOURCE_DIR}/eval "-DFORBIDDEN=ingest/;sim/recorder.h;train/;features/"
                 -P ${CMAKE_SOURCE_DIR}/cmake/check_includes.cmake)
