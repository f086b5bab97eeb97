omla_add_test(model_test
  SOURCES policy_test.cpp lora_test.cpp encoders_test.cpp fused_forward_test.cpp config_test.cpp text_test.cpp augment_test.cpp checkpoint_test.cpp modules_test.cpp dropout_test.cpp sequence_test.cpp batched_matmul_test.cpp layer_norm_test.cpp
  LIBS omla_model)
# reuse the model library's precompiled <torch/torch.h> (omla_add_test compiles tests -fPIC to match it)
target_precompile_headers(model_test REUSE_FROM omla_model)
# model/ builds on core/ alone: no header of another stage (docs/architecture.md, "No upward arrows")
add_test(NAME ModelIncludes.CoreOnly
         COMMAND ${CMAKE_COMMAND} -DSTAGE_DIR=${CMAKE_SOURCE_DIR}/model
                 "-DFORBIDDEN=formats/;ingest/;sim/;features/;index/;train/;eval/;view/;pipeline/;serve/;tools/"
                 -P ${CMAKE_SOURCE_DIR}/cmake/check_includes.cmake)
