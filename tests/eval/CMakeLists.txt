omla_add_test(eval_test SOURCES experiment_test.cpp metrics_test.cpp offline_test.cpp policy_inputs_test.cpp report_test.cpp rollout_test.cpp tsne_test.cpp LIBS omla_eval)
target_precompile_headers(eval_test REUSE_FROM omla_model)
