omla_add_test(model_test
  SOURCES policy_test.cpp lora_test.cpp
  LIBS omla_model)
# reuse the model library's precompiled <torch/torch.h>; it was built -fPIC, so compile these -fPIC too
# (an executable's default -fPIE would make GCC reject the PCH and parse torch again)
target_precompile_headers(model_test REUSE_FROM omla_model)
target_compile_options(model_test PRIVATE -fPIC)
