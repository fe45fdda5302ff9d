add_executable(flipcore_bench bench_main.cpp)
target_link_libraries(flipcore_bench PRIVATE flipcore)
target_compile_options(flipcore_bench PRIVATE -Wall -Wextra)
