cmake_minimum_required(VERSION 3.18)
project(omla VERSION 0.1.0 LANGUAGES C CXX)

# one build for the whole pipeline: each stage folder is a library, tools/ the omla binary
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "build type" FORCE)
endif()

option(OMLA_SANITIZE "build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(OMLA_BUILD_TESTS "build the GoogleTest suite" ON)
option(OMLA_BUILD_BENCH "build the benchmarks" ON)
option(OMLA_FUZZ "build libFuzzer targets (needs clang)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

if(OMLA_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(OmlaHelpers)

find_package(Threads REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)

include_directories(${CMAKE_CURRENT_SOURCE_DIR})

# stages in pipeline order; a stage is built once its folder has a CMakeLists.txt
# (OMLA_SKIP_STAGES="sim;model" leaves some out, e.g. while they are being written)
set(OMLA_SKIP_STAGES "" CACHE STRING "stages not to build")
set(OMLA_ALL_STAGES core formats record ingest sim model features index train eval serve view pipeline)
set(OMLA_STAGES "")
foreach(stage ${OMLA_ALL_STAGES})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${stage}/CMakeLists.txt AND NOT stage IN_LIST OMLA_SKIP_STAGES)
    list(APPEND OMLA_STAGES ${stage})
    add_subdirectory(${stage})
  endif()
endforeach()

add_subdirectory(tools)

if(OMLA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(OMLA_BUILD_BENCH)
  add_subdirectory(bench)
endif()
