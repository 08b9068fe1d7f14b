// SPDX-License-Identifier: Apache-2.0
/* flake_sim.cl — the explicit-flake ground truth, one work-item per texel (flake_sim.h).
 * Output: out[c * count + g] for the SPK_SIM_OUTPUTS outputs of texel first_texel + g. */

__kernel void simulate_flakes(const SparkleParams params, const FlakeSimSetup setup, __global float* out,
                              const int first_texel, const int count) {
    int g = (int)get_global_id(0);
    if (g >= count) return;
    real values[SPK_SIM_OUTPUTS];
    spk_simulate_texel(&params, &setup, (unsigned int)(first_texel + g), values);
    for (int c = 0; c < SPK_SIM_OUTPUTS; ++c) out[c * count + g] = (float)values[c];
}
