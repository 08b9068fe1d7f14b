// SPDX-License-Identifier: Apache-2.0
/* prelude.cl — prepended to every program: precision and reproducibility settings.
 * No fused multiply-add contraction, so results do not depend on the compiler's choice. */
#pragma OPENCL FP_CONTRACT OFF
#ifdef SPARKLE_REAL_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
#else
typedef float real;
#endif
