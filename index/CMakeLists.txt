# exact anchor lookup (BLAS sgemm), per-task anchor tables and the faiss global index
if(NOT TARGET omla_cache_reader)
  message(FATAL_ERROR "index/ reads the feature caches through omla_cache_reader (features/): "
                      "leave features out of OMLA_SKIP_STAGES, or skip index too")
endif()
find_package(OpenMP REQUIRED)  # before faiss: its exported target needs OpenMP::OpenMP_CXX
find_package(faiss REQUIRED)

add_library(omla_index
  anchor_table.cpp
  blas_threads.cpp
  exact_search.cpp
  features.cpp
  global_index.cpp
)
# faiss's link interface carries the BLAS (libblas.so) that exact_search.cpp's sgemm_ calls
target_link_libraries(omla_index PUBLIC omla_formats omla_cache_reader PRIVATE faiss OpenMP::OpenMP_CXX ${CMAKE_DL_LIBS})
