/* bake.cl — one work-item per texel of a chunk of the flattened (level, φ_d, θ_d, θ_h) grid.
 * The maths is in sparkle_model.h, which the host prepends to this file when it builds the program
 * (and, when the device has fp64 and double precision is asked for, defines SPARKLE_REAL_DOUBLE).
 * Output is planar: channel c of the chunk's texel g is out[c * count + g], always float. */

__kernel void bake_texels(const SparkleParams params, __global const float* shape,
                          __global float* out, const int first_texel, const int count) {
    int g = (int)get_global_id(0);
    if (g >= count) return;
    real values[SPK_CHANNELS];
    spk_evaluate_texel(&params, shape, first_texel + g, values);
    for (int c = 0; c < SPK_CHANNELS; ++c) out[c * count + g] = (float)values[c];
}
