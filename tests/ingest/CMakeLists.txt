omla_add_test(ingest_test
  SOURCES ros_bag_test.cpp realsense_bag_test.cpp robot_log_test.cpp libero_ingest_test.cpp realsense_ingest_test.cpp
  LIBS omla_ingest)
