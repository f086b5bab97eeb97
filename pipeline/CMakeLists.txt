# omla_pipeline: `omla experiment`, every stage as one reproducible job. The top stage: the only library that
# may depend on every other one (demos from sim, ingest, pretraining and adaptation in train, the feature cache,
# evaluation and the report in eval).
add_library(omla_pipeline
  experiment.cpp
)
target_link_libraries(omla_pipeline PUBLIC omla_eval omla_train omla_features omla_ingest omla_sim omla_model omla_formats omla_core)
target_precompile_headers(omla_pipeline REUSE_FROM omla_model)
