// SPDX-License-Identifier: Apache-2.0
/* sum_methods.cl — one law of the sparkle sum (SPK_SUM_*, sum_reference.h) at `count` points
 * (N, Hκ) = (points[2g], points[2g + 1]): out[g * SPK_QUANTILES + i]. For the accuracy and cost
 * map (docs/accuracy.md) and the tests; scratch holds setup.lattice_max reals per point. */

__kernel void sum_quantiles(const SparkleParams params, const SumReferenceSetup setup, __global const float* shape,
                            __global const real* cdf_integral, __global const float* points, __global real* scratch,
                            __global float* out, const int method, const int count) {
    int g = (int)get_global_id(0);
    if (g >= count) return;
    real q[SPK_QUANTILES];
    spk_sum_by_method(&params, &setup, method, shape, cdf_integral, (real)points[2 * g], (real)points[2 * g + 1],
                      (unsigned int)g, scratch + (size_t)g * (size_t)setup.lattice_max, q);
    for (int i = 0; i < SPK_QUANTILES; ++i) out[g * SPK_QUANTILES + i] = (float)q[i];
}
