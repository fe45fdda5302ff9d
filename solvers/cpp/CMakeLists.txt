cmake_minimum_required(VERSION 3.18)
project(flipcore LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
option(FLIPBENCH_PYTHON "Build the nanobind module" OFF)
option(FLIPBENCH_TESTS "Build the GoogleTest tests" ON)
option(FLIPBENCH_NATIVE "Compile with -march=native" OFF)

add_library(flipcore STATIC src/version.cpp)
target_include_directories(flipcore PUBLIC include)
target_compile_options(flipcore PRIVATE -Wall -Wextra)
set_target_properties(flipcore PROPERTIES POSITION_INDEPENDENT_CODE ON)

if(FLIPBENCH_PYTHON)
  find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
  find_package(nanobind CONFIG REQUIRED)
  nanobind_add_module(_core python/module.cpp)
  target_link_libraries(_core PRIVATE flipcore)
  install(TARGETS _core LIBRARY DESTINATION flipbench)
endif()
