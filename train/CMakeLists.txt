# omla_train: pretraining, the LoRA / ER / SeqFT baselines and OMLA (libtorch, c10d Gloo for data parallelism)
add_library(omla_train
  options.cpp
  data.cpp
  loop.cpp
  weight_average.cpp
  distributed.cpp
  meta.cpp
  pretrain.cpp
  adapt.cpp
  method.cpp
  method_omla.cpp
  method_er.cpp
)
target_link_libraries(omla_train PUBLIC omla_features omla_index omla_model omla_formats)
target_precompile_headers(omla_train REUSE_FROM omla_model)
