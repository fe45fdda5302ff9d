cmake_minimum_required(VERSION 3.18)
project(flipcore LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(FLIPBENCH_PYTHON "Build the nanobind module flipbench._core" OFF)
option(FLIPBENCH_TESTS "Build the GoogleTest tests" ON)
option(FLIPBENCH_BENCH "Build the native benchmark executable" OFF)
option(FLIPBENCH_NATIVE "Compile with -march=native (not portable)" OFF)
option(FLIPBENCH_X86_64_V3 "Compile for x86-64-v3 (AVX2; Haswell and later, not portable)" OFF)
option(FLIPBENCH_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)

find_package(OpenMP COMPONENTS CXX)

add_library(flipcore STATIC
  src/advect.cpp
  src/config.cpp
  src/density.cpp
  src/density_correction.cpp
  src/extrapolate.cpp
  src/gravity.cpp
  src/local_scope.cpp
  src/mic0.cpp
  src/multigrid.cpp
  src/poisson.cpp
  src/resample.cpp
  src/pressure.cpp
  src/solver.cpp
  src/sort.cpp
  src/state.cpp
  src/threshold.cpp
  src/transfer.cpp
  src/version.cpp
  src/viscosity.cpp
  src/walls.cpp)
target_include_directories(flipcore PUBLIC include)
# -ffp-contract=off: no multiply-add is fused where the target has FMA (the
# AVX2 clones of dispatch.hpp, -march options), so every build computes
# the same bits; on plain x86-64 it changes nothing.
target_compile_options(flipcore PRIVATE -Wall -Wextra -ffp-contract=off)
set_target_properties(flipcore PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(CMAKE_BUILD_TYPE STREQUAL "Release")
  target_compile_options(flipcore PRIVATE -O3)
endif()
if(OpenMP_CXX_FOUND)
  target_link_libraries(flipcore PUBLIC OpenMP::OpenMP_CXX)
endif()
if(FLIPBENCH_NATIVE)
  target_compile_options(flipcore PRIVATE -march=native)
elseif(FLIPBENCH_X86_64_V3)
  target_compile_options(flipcore PRIVATE -march=x86-64-v3)
endif()
if(FLIPBENCH_SANITIZE)
  set(FLIPBENCH_SANITIZE_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  target_compile_options(flipcore PUBLIC ${FLIPBENCH_SANITIZE_FLAGS})
  target_link_options(flipcore PUBLIC ${FLIPBENCH_SANITIZE_FLAGS})
endif()

if(FLIPBENCH_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(FLIPBENCH_BENCH)
  add_subdirectory(bench)
endif()

if(FLIPBENCH_PYTHON)
  find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
  find_package(nanobind CONFIG REQUIRED)
  nanobind_add_module(_core NB_STATIC python/module.cpp)
  target_link_libraries(_core PRIVATE flipcore)
  string(TOUPPER "${CMAKE_BUILD_TYPE}" FLIPBENCH_BUILD_TYPE_UPPER)
  # The flags the core is compiled with, as build_info() reports them (Release: -O3 -DNDEBUG).
  string(STRIP "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${FLIPBENCH_BUILD_TYPE_UPPER}}" FLIPBENCH_FLAGS_TEXT)
  string(APPEND FLIPBENCH_FLAGS_TEXT " -ffp-contract=off")
  if(FLIPBENCH_NATIVE)
    string(APPEND FLIPBENCH_FLAGS_TEXT " -march=native")
  elseif(FLIPBENCH_X86_64_V3)
    string(APPEND FLIPBENCH_FLAGS_TEXT " -march=x86-64-v3")
  endif()
  if(OpenMP_CXX_FOUND)
    string(APPEND FLIPBENCH_FLAGS_TEXT " ${OpenMP_CXX_FLAGS}")
  endif()
  target_compile_definitions(_core PRIVATE FLIPBENCH_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
                             FLIPBENCH_CXX_FLAGS="${FLIPBENCH_FLAGS_TEXT}")
  install(TARGETS _core LIBRARY DESTINATION flipbench)
  # The case library and the reference data travel with the wheel, so an installed
  # flipbench works outside a checkout (harness/flipbench/paths.py finds them).
  foreach(data_dir cases reference sweeps)
    if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/../../${data_dir}")
      install(DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/../../${data_dir}" DESTINATION flipbench/data)
    endif()
  endforeach()
  # The report plans and profiles (reports/<name>/plan.yaml, profile.yaml) too, without the
  # outputs beside them, so `flipbench report NAME` works outside a checkout.
  file(GLOB report_plans RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}/../../reports"
       "${CMAKE_CURRENT_SOURCE_DIR}/../../reports/*/plan.yaml"
       "${CMAKE_CURRENT_SOURCE_DIR}/../../reports/*/profile.yaml")
  foreach(report_plan ${report_plans})
    get_filename_component(report_name "${report_plan}" DIRECTORY)
    install(FILES "${CMAKE_CURRENT_SOURCE_DIR}/../../reports/${report_plan}"
            DESTINATION "flipbench/data/reports/${report_name}")
  endforeach()
endif()
