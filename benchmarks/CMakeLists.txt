# Google Benchmark of the library (benchmarks/run.sh runs it together with the CLI timings).
find_package(benchmark REQUIRED)

add_executable(bench_bake bench_bake.cpp)
target_link_libraries(bench_bake PRIVATE sparkle_lib benchmark::benchmark)
target_compile_options(bench_bake PRIVATE -Wall -Wextra -Wno-ignored-attributes)
