find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(flipcore_tests
  apic_test.cpp
  density_correction_test.cpp
  advect_test.cpp
  determinism_test.cpp
  extrapolate_test.cpp
  idp_test.cpp
  lattice_counts_test.cpp
  local_scope_test.cpp
  poisson_test.cpp
  pressure_test.cpp
  stencil_batch_test.cpp
  step_order_test.cpp
  still_tank_test.cpp
  stress_test.cpp
  sweep_schedule_test.cpp
  threshold_test.cpp
  transfer_test.cpp
  walls_test.cpp)
target_link_libraries(flipcore_tests PRIVATE flipcore GTest::gtest_main)
target_include_directories(flipcore_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../src)
target_compile_options(flipcore_tests PRIVATE -Wall -Wextra)
gtest_discover_tests(flipcore_tests DISCOVERY_TIMEOUT 60)

# Its own executable: it replaces the global operator new to count allocations.
add_executable(flipcore_allocation_test allocation_test.cpp)
target_link_libraries(flipcore_allocation_test PRIVATE flipcore GTest::gtest_main)
target_include_directories(flipcore_allocation_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../src)
target_compile_options(flipcore_allocation_test PRIVATE -Wall -Wextra)
gtest_discover_tests(flipcore_allocation_test DISCOVERY_TIMEOUT 60)
