# omla_model: the vision-language policy and its LoRA adapters (libtorch C++ frontend).
# libtorch: Debian's libtorch-dev (CPU) by default; a CUDA libtorch 2.x via -DCMAKE_PREFIX_PATH (docs/model.md).
find_package(Torch REQUIRED)
# find_package's imported targets are local to this folder; tools/ and the other stages link omla_model,
# whose interface names them, so make them global (CMake >= 3.24 could say find_package(... GLOBAL)).
get_property(omla_torch_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(t ${omla_torch_targets})
  get_target_property(omla_is_global ${t} IMPORTED_GLOBAL)
  if(NOT omla_is_global)
    set_target_properties(${t} PROPERTIES IMPORTED_GLOBAL TRUE)
  endif()
endforeach()

add_library(omla_model
  config.cpp
  modules.cpp
  batched_matmul.cpp
  layer_norm.cpp
  dropout.cpp
  encoders.cpp
  sequence.cpp
  lora.cpp
  checkpoint.cpp
  text.cpp
  policy.cpp
  augment.cpp
)
# batched_matmul.cpp calls the BLAS's sgemm_ itself (the one libtorch loads: OpenBLAS here)
find_package(BLAS REQUIRED)
target_link_libraries(omla_model PUBLIC omla_core ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json PRIVATE BLAS::BLAS)
# torch headers are third-party: no warnings from them
target_include_directories(omla_model SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
# one precompiled <torch/torch.h> (~9 s per TU instead of ~16 s); tests and benchmarks reuse it (REUSE_FROM)
target_precompile_headers(omla_model PRIVATE <torch/torch.h>)
