# SPDX-License-Identifier: Apache-2.0
# Google Benchmark of the library (benchmarks/run.sh runs it together with the CLI timings).
find_package(benchmark REQUIRED)

add_executable(bench_bake bench_bake.cpp)
target_link_libraries(bench_bake PRIVATE sparkle_baker benchmark::benchmark)
target_compile_options(bench_bake PRIVATE -Wall -Wextra -Wno-ignored-attributes)

# Accuracy maps for docs/accuracy.md (benchmarks/plot_accuracy.py draws them).
add_executable(accuracy_map accuracy_map.cpp)
target_link_libraries(accuracy_map PRIVATE sparkle_baker)
target_compile_options(accuracy_map PRIVATE -Wall -Wextra -Wno-ignored-attributes)

# The drawn variance against var.RGB (docs/lut-format.md, sec. 11).
add_executable(draw_variance draw_variance.cpp)
target_link_libraries(draw_variance PRIVATE sparkle_baker)
target_compile_options(draw_variance PRIVATE -Wall -Wextra -Wno-ignored-attributes)

# The LUT against the explicit-occluder ground truth (docs/accuracy.md, occlusion).
add_executable(occlusion_accuracy occlusion_accuracy.cpp)
target_link_libraries(occlusion_accuracy PRIVATE sparkle_baker)
target_compile_options(occlusion_accuracy PRIVATE -Wall -Wextra -Wno-ignored-attributes)

# Multiply scattered light of an explicit flake layer, which the sparkle model leaves out.
add_executable(multi_bounce multi_bounce.cpp)
target_link_libraries(multi_bounce PRIVATE sparkle_baker)
target_compile_options(multi_bounce PRIVATE -Wall -Wextra -Wno-ignored-attributes)

# A 1920 x 1080 frame's sparkle shading through the GLSL (headless EGL) and the reference consumer.
add_executable(glsl_frame glsl_frame.cpp)
target_link_libraries(glsl_frame PRIVATE sparkle_baker sparkle_render)
target_compile_options(glsl_frame PRIVATE -Wall -Wextra -Wno-ignored-attributes)

# The LUT's images against the explicit-flake ground truth (docs/rendering.md).
add_executable(image_truth image_truth.cpp)
target_link_libraries(image_truth PRIVATE sparkle_truth)
target_compile_options(image_truth PRIVATE -Wall -Wextra -Wno-ignored-attributes)

# Temporal stability on camera paths against the explicit-flake truth (docs/rendering.md).
add_executable(path_stability path_stability.cpp)
target_link_libraries(path_stability PRIVATE sparkle_truth)
target_compile_options(path_stability PRIVATE -Wall -Wextra -Wno-ignored-attributes)

# The OpenCL bake against the same maths compiled on the host with OpenMP (issue 13's baseline):
# native code, no FMA contraction (as the kernels' FP_CONTRACT OFF).
find_package(OpenMP REQUIRED COMPONENTS CXX)
add_executable(cpu_baseline cpu_baseline.cpp)
target_link_libraries(cpu_baseline PRIVATE sparkle_baker OpenMP::OpenMP_CXX)
target_compile_options(cpu_baseline PRIVATE -O3 -march=native -ffp-contract=off -Wall -Wextra -Wno-ignored-attributes)
