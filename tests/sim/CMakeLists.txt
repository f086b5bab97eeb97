find_package(HDF5 REQUIRED COMPONENTS C)
omla_add_test(sim_test
  SOURCES suite_test.cpp shapes_test.cpp model_xml_test.cpp render_test.cpp recorder_test.cpp env_test.cpp expert_test.cpp libero_writer_test.cpp contact_sheet_test.cpp bag_export_test.cpp episode_test.cpp
  LIBS omla_sim omla_ingest ${HDF5_C_LIBRARIES} ${HDF5_LIBRARIES})
target_include_directories(sim_test PRIVATE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
