// SPDX-License-Identifier: Apache-2.0
// A baked sparkle LUT in memory and as one self-describing OpenEXR file (docs/lut-format.md).
#pragma once
#include <array>
#include <atomic>
#include <functional>
#include <memory>
#include <utility>
#include <stdexcept>
#include <string>
#include <vector>

#include "sparkle/config.hpp"
#include "sparkle/model.hpp"

namespace sparkle {

// 2: the per-texel `method` and `source` channels; 3: `occlusion`; 4: the refracted directions' axes,
// the channels reduced by the air factors, sparkleResinIndex and sparkleSourceRadius; 5: the axes'
// ranges cut to the scene's angles (sparkleThetaHMax, sparkleThetaDAirMax)
constexpr int kLutFormatVersion = 5;

// Memory for a bulk buffer of `bytes`: from 8 MiB aligned to 2 MiB and marked for the kernel's
// transparent huge pages (MADV_HUGEPAGE), so that its first touch takes one page fault per 2 MiB
// instead of one per 4 kiB; smaller ones from operator new. Throws std::bad_alloc. free_bulk takes
// the same byte count.
void* allocate_bulk(std::size_t bytes);
void free_bulk(void* p, std::size_t bytes) noexcept;

// An allocator whose resize leaves floats uninitialised: a bake writes every value, and zero-filling
// gigabytes on one thread first would serialise what the devices then do in parallel.
template <class T>
struct UninitialisedAllocator : std::allocator<T> {
    template <class U>
    struct rebind {
        using other = UninitialisedAllocator<U>;
    };
    UninitialisedAllocator() = default;
    template <class U>
    UninitialisedAllocator(const UninitialisedAllocator<U>& /*other*/) noexcept {}
    template <class U>
    void construct(U* p) noexcept {
        ::new (static_cast<void*>(p)) U;
    }
    template <class U, class... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
    T* allocate(std::size_t n) { return static_cast<T*>(allocate_bulk(n * sizeof(T))); }
    void deallocate(T* p, std::size_t n) noexcept { free_bulk(p, n * sizeof(T)); }
};
using FloatBuffer = std::vector<float, UninitialisedAllocator<float>>;

// Probability levels u_m of the stored quantiles of X given K >= 1 (docs/lut-format.md).
const std::array<double, kQuantileCount>& quantile_levels();

// Footprint area Σ_k of a level-k texel, mm², and the viewing distance at which one camera pixel
// of config.pixel_angle covers that footprint's side at normal view, m.
double level_footprint(const BakeConfig& config, int level);
double level_distance(const BakeConfig& config, int level);

// The exponent p of the θ_h' axis, θ_h' = θ_h,max (i/(res − 1))^p (docs/lut-format.md §3): from 1
// (linear) for broad flake laws to 2 for narrow ones, chosen from the tilt spread and thetaHRes.
double theta_h_warp(const BakeConfig& config);

// The angular domain the axes span (docs/lut-format.md §3), radians: θ_h' up to theta_h_max and
// θ_d' up to asin(sin(theta_d_air_max)/n). Over the whole hemisphere (the scene's light and view
// angles 90°) θ_c = asin(1/n) and π/2. A scene whose light stays within θ_l,max and view within
// θ_v,max of the normal refracts into θ_l' ≤ a = asin(sin θ_l,max / n) and θ_v' ≤ b likewise;
// then θ_h' ≤ (a + b)/2 (h' is the midpoint of the arc from l' to v', and the angle from the
// normal is convex along arcs inside the cone) and θ_d' ≤ (a + b)/2 (half the angle between l'
// and v'): both bounds are met, θ_h' by l', v' at a and b in one azimuth, θ_d' in opposite ones.
struct AxisDomain {
    double theta_h_max = 0, theta_d_air_max = 0;
};
AxisDomain axis_domain(const BakeConfig& config);
// The axes as the kernels' maths takes them (warp, ranges, resolutions).
ref_double::SparkleAxes lut_axes(const BakeConfig& config);

// The LUT's channel names in kernel channel order: N, P0, mean.{R,G,B}, sparkle.{R,G,B},
// var.{R,G,B}, quantile.00 … quantile.19, method (SPK_SUM_* of the law that served the texel),
// source (0 small-source formula, 1 the disk integrated), shape (the coordinate of the sum's
// shape: Hκ, or Δ for shared occluders).
const std::vector<std::string>& channel_names();

// The law of the sum per pixel (docs/lut-format.md §5): quantiles of X given K ≥ 1 divided by
// their conditional mean N/(1 − e^{−N}), on rows ln N = log_n_min + r·log_n_step (r < rows) and
// columns coordinate_min + c·coordinate_step (c < columns) of the shape coordinate, laid out
// values[(c·rows + r)·20 + m]. The consumer and the shaders read it bilinearly at the pixel's own
// N and coordinate (spk_shape_table_quantiles), so the quantiles follow N exactly where N changes
// fast across a texel (near the horizon); the quantile channels are the same law at texel centres.
struct ShapeLaw {
    int rows = 0, columns = 0;
    float log_n_min = 0, log_n_step = 1, coordinate_min = 0, coordinate_step = 1;
    std::vector<float> values;
};

// The light's transmittances (docs/lut-format.md §5): τ₁ and τ₂, the Fresnel transmittance T into
// the resin and its square averaged over the source's disk above the horizon with weights cos θ_s,
// over T(c_l) and T(c_l)² (c_l the visible cosine), at the air angles θ_l = 90°·(1 − (1 − x)²),
// x = j/(nodes − 1), of its centre (fine steps at the horizon): values[2j] = τ₁/T(c_l),
// values[2j + 1] = τ₂/T(c_l)²; linear in x between the nodes (light_transmittances in
// consumer.hpp). For the sun both are 1 but within ρ of the horizon.
struct LightTable {
    int nodes = 0;
    std::vector<float> values;
};

struct Lut {
    BakeConfig config;          // the effective configuration it was baked with
    FloatBuffer data;           // planar: data[channel * texel_count() + texel]
    std::string software;       // "sparkle x.y.z"
    std::string devices;        // the devices that computed texels (the data do not depend on them)
    std::string sum_method;     // which law of the sum served which N (the bake fills it)
    std::string source_method;  // how the source was treated per texel (the bake fills it)
    // How an --interp-tolerance bake chose its grid (sparkleResolutionSearch); empty otherwise.
    std::string resolution_search;
    ShapeLaw shape;    // the law of the sum at any N and shape coordinate
    LightTable light;  // the light's transmittances τ₁, τ₂ by θ_l

    size_t texels_per_level() const { return size_t(config.theta_h_res) * config.theta_d_res * config.phi_d_res; }
    size_t texel_count() const { return texels_per_level() * config.levels; }
    // Texel t = ((level·phi_d_res + k)·theta_d_res + j)·theta_h_res + i; the EXR atlas row of
    // (level, k, j) is t / theta_h_res and its column i.
    size_t texel_index(int level, int k, int j, int i) const {
        return ((size_t(level) * config.phi_d_res + k) * config.theta_d_res + j) * config.theta_h_res + i;
    }
    float value(int channel, size_t texel) const { return data[channel * texel_count() + texel]; }
};

// The non-finite values of a LUT's data: how many, and the first one's channel, texel and value.
// A branch-free scan on every core (memory speed: ~0.1 s for a 2 GB LUT on 2 cores).
struct NonFiniteValues {
    size_t count = 0;
    int channel = 0;
    size_t texel = 0;
    float value = 0;
};
NonFiniteValues find_non_finite(const Lut& lut);
size_t count_non_finite(const float* values, size_t count);  // the scan's kernel, one thread
// The same scan while copying `count` floats to `to` (one pass over them, not two).
size_t copy_counting_non_finite(const float* from, size_t count, float* to);

// "level L, phi_d K, theta_d J, theta_h I" of a flattened texel index.
std::string describe_texel(const Lut& lut, size_t texel);

class LutWriteCancelled : public std::runtime_error {
public:
    LutWriteCancelled() : std::runtime_error("writing the LUT was cancelled") {}
};

class LutReadCancelled : public std::runtime_error {
public:
    LutReadCancelled() : std::runtime_error("reading the LUT was cancelled") {}
};

// Writes atomically: a temporary file in the target folder (lut_temporary_path), renamed over
// `path` only once it is complete and synced to disk; on any error the temporary is removed and
// `path` is untouched. Refuses a `path` that exists and is not a regular file (a FIFO, a device, a
// symbolic link: the rename would replace it). First removes the temporaries of `path` that
// writers killed during their write left behind (remove_stale_temporaries). Throws
// std::exception; LutWriteCancelled when `cancel` is set and becomes true before the rename.
// `progress`, when given, hears the share of the pixels written (after each block of 256 rows).
// `compression`: the codec (ZIP by default).
// Two writes of the same path at once in one process are not supported (they share a temporary).
// The lossless OpenEXR codecs a LUT is written with, all of which read_lut reads (docs/lut-format.md
// §1): ZIP (16-scanline zlib blocks), ZIPS (one-scanline zlib), RLE and none.
enum class LutCompression { Zip, Zips, Rle, None };
// "zip", "zips", "rle", "none": the values of `sparkle bake --compression`.
const char* compression_name(LutCompression compression);
// The codec of a name; std::invalid_argument naming the allowed ones otherwise.
LutCompression compression_from_name(const std::string& name);

void write_lut(const std::string& path, const Lut& lut, const std::atomic<bool>* cancel = nullptr,
               const std::function<void(double)>& progress = {}, LutCompression compression = LutCompression::None);

// The temporary that process `pid` writes `path` through: ".NAME.tmp-PID" in the same folder;
// where that would exceed the folder's limit on a name (255 bytes), NAME is cut and followed by a
// hash of the whole name.
std::string lut_temporary_path(const std::string& path, long pid);

// What a path that is not a regular file is, for messages ("a FIFO", "a symbolic link", …), from
// its lstat mode.
std::string file_kind(unsigned int mode);

// Removes the temporaries of `path` (lut_temporary_path of any PID) whose process no longer
// exists (kill(pid, 0) fails with ESRCH): the leftovers of a writer killed by SIGKILL or a crash.
// Those of running processes, this one's included, are kept. Returns how many it removed.
size_t remove_stale_temporaries(const std::string& path);

// Reads a LUT written by write_lut; throws std::runtime_error naming the file and what is wrong.
// Nothing in the file is trusted: a path that is not a regular file (a FIFO, a folder, a device)
// is refused without waiting on it; the file must be one single-part scanline image; its embedded
// configuration must pass validate() and agree with the header's grid attributes, its data window
// and channels; and the file must be large enough to hold that many pixels (every block offset
// inside the file, no more than the codec's largest expansion) — all before the pixels are
// allocated. LutReadCancelled when `cancel` is set and becomes true (checked every 256 rows).
Lut read_lut(const std::string& path, const std::atomic<bool>* cancel = nullptr);

}  // namespace sparkle
