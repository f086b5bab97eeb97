omla_add_test(eval_test SOURCES metrics_test.cpp tsne_test.cpp rollout_test.cpp LIBS omla_eval)
target_precompile_headers(eval_test REUSE_FROM omla_model)
