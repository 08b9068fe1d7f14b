# SPDX-License-Identifier: Apache-2.0
# Writes OUTPUT, a C++ file holding the kernel sources as raw string literals, so that the binary
# works from any folder. Run by add_custom_command whenever a kernel file changes.
file(READ "${KERNEL_DIR}/prelude.cl" prelude)
file(READ "${KERNEL_DIR}/sparkle_model.h" model)
file(READ "${KERNEL_DIR}/bake.cl" bake)
file(READ "${KERNEL_DIR}/flake_sim.h" flake_sim_h)
file(READ "${KERNEL_DIR}/flake_sim.cl" flake_sim)
file(READ "${KERNEL_DIR}/sum_reference.h" sum_reference_h)
file(READ "${KERNEL_DIR}/sum_methods.cl" sum_methods)
set(delim "SPK_SOURCE")
file(WRITE "${OUTPUT}" "// Generated from kernels/ by cmake/embed_kernels.cmake; do not edit.\n"
  "namespace sparkle {\n"
  "extern const char* const kEmbeddedPrelude = R\"${delim}(${prelude})${delim}\";\n"
  "extern const char* const kEmbeddedModel = R\"${delim}(${model})${delim}\";\n"
  "extern const char* const kEmbeddedBake = R\"${delim}(${bake})${delim}\";\n"
  "extern const char* const kEmbeddedFlakeSimHeader = R\"${delim}(${flake_sim_h})${delim}\";\n"
  "extern const char* const kEmbeddedFlakeSim = R\"${delim}(${flake_sim})${delim}\";\n"
  "extern const char* const kEmbeddedSumReferenceHeader = R\"${delim}(${sum_reference_h})${delim}\";\n"
  "extern const char* const kEmbeddedSumMethods = R\"${delim}(${sum_methods})${delim}\";\n"
  "}\n")
