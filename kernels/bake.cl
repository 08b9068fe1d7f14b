// SPDX-License-Identifier: Apache-2.0
/* bake.cl — one work-item per angular texel (k·res_d + j)·res_h + i of a chunk, for every level:
 * the moments are computed once at level 0 and scaled (spk_level_statistics_shared in sparkle_model.h,
 * which the host prepends to this file, defining SPARKLE_REAL_DOUBLE for fp64 when asked).
 * Output is planar per chunk: channel c of level L of the chunk's texel g is
 * out[(L * SPK_CHANNELS + c) * SPK_PLANE_STRIDE(count) + g], always float. */

__kernel void bake_texels(const SparkleParams params, __global const float* shape, __global float* out,
                          const int first_texel, const int count) {
    int g = (int)get_global_id(0), stride = SPK_PLANE_STRIDE(count);
    if (g >= count) return;
    real base[SPK_CH_QUANTILE], depth[3], values[SPK_CHANNELS], light;
    int source = spk_angular_moments(&params, first_texel + g, base, depth, &light);
    SparkleSumShared shared = spk_level_shared(&params, depth);
    for (int level = 0; level < params.levels; ++level) {
        spk_level_statistics_shared(&params, shape, base, source, level, light, &shared, values);
        for (int c = 0; c < SPK_CHANNELS; ++c) out[(level * SPK_CHANNELS + c) * stride + g] = (float)values[c];
    }
}

/* Every member of the parameter block as this device reads it, in declaration order (the layout
 * check of SPK_PARAMS_REALS in sparkle_model.h). */
__kernel void echo_params(const SparkleParams params, __global real* reals, __global float* floats,
                          __global int* ints) {
    if (get_global_id(0) != 0) return;
    int r = 0, f = 0, n = 0;
#define SPK_ECHO_REAL(name, count) \
    for (int e = 0; e < (count); ++e) reals[r++] = ((const real*)&params.name)[e];
#define SPK_ECHO_FLOAT(name, count) \
    for (int e = 0; e < (count); ++e) floats[f++] = ((const float*)&params.name)[e];
#define SPK_ECHO_INT(name, count) \
    for (int e = 0; e < (count); ++e) ints[n++] = ((const int*)&params.name)[e];
    SPK_PARAMS_REALS(SPK_ECHO_REAL)
    SPK_PARAMS_FLOATS(SPK_ECHO_FLOAT)
    SPK_PARAMS_INTS(SPK_ECHO_INT)
#undef SPK_ECHO_REAL
#undef SPK_ECHO_FLOAT
#undef SPK_ECHO_INT
}
