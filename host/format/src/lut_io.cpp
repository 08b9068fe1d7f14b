// SPDX-License-Identifier: Apache-2.0
#include <IexBaseExc.h>
#include <ImfChannelList.h>
#include <ImfFloatAttribute.h>
#include <ImfFloatVectorAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfIntAttribute.h>
#include <ImfOutputFile.h>
#include <ImfStringAttribute.h>
#include <ImfIO.h>
#include <ImfThreading.h>
#include <ImfVersion.h>
#include <fcntl.h>
#include <signal.h>  // NOLINT(modernize-deprecated-headers): POSIX kill(), not <csignal>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <new>
#include <sstream>
#include <stdexcept>
#include <system_error>
#include <thread>

#include "sparkle/lut.hpp"
#include "exr_staging.hpp"

namespace sparkle {
using detail::commit_staged;
using detail::stage_exr;
namespace {

const char* kUnits = "N, mean, sparkle and var are reduced: divided by the air factors c_l (the source's visible "
                     "cosine), T_l T_v (Fresnel transmittances), docs/lut-format.md sec. 5; the physical values are "
                     "N = N c_l, mean T_l T_v, sparkle T_l T_v / c_l, var (T_l T_v)^2 / c_l. "
                     "N: mean count of visible sparkles in the texel footprint (1); P0: probability of no sparkle at "
                     "the texel centre, 1 beyond the critical cone (1); mean: <L>/E, mean flake luminance per unit "
                     "irradiance (sr^-1); sparkle: <L_1>/E, mean "
                     "luminance of one visible sparkle spread over the footprint (sr^-1); var: variance of the texel's "
                     "sparkle sum / E^2 (sr^-2); quantile: quantiles of the sum given at least one sparkle, in "
                     "units of one mean sparkle (1); method: the law of the sum that served the texel (code: 0 "
                     "exact table, 1 Cornish-Fisher, 2 Gaussian); source: how the source entered (code: 0 "
                     "small-source formula, 1 disk integrated); footprints: mm^2; distances: m; angles: radians";
const char* kAxes =
    "half/difference angles of the refracted directions l', v' (resin index sparkleResinIndex), "
    "x: i in [0, thetaHRes), theta_h' = sparkleThetaHMax (i / (thetaHRes - 1))^p, p = sparkleThetaHWarp; "
    "y: ((level * phiDRes + k) * thetaDRes + j), theta_d' = asin(sin(sparkleThetaDAirMax j / (thetaDRes - 1)) / "
    "sparkleResinIndex), phi_d' = pi k / (phiDRes - 1) (pi/2 if phiDRes = 1); over the whole hemisphere "
    "sparkleThetaHMax = asin(1 / sparkleResinIndex) and sparkleThetaDAirMax = pi/2; level: "
    "footprint baseFootprint * 4^level, distance x2 per level";

std::string join(const std::vector<float>& v) {
    std::ostringstream out;
    for (size_t i = 0; i < v.size(); ++i) out << (i ? " " : "") << format_number(v[i]);
    return out.str();
}

template <class A>
const A& attribute(const Imf::Header& h, const char* name, const std::string& path) {
    const A* a = h.findTypedAttribute<A>(name);
    if (!a) throw std::runtime_error(path + ": not a sparkle LUT (missing attribute " + name + ")");
    return *a;
}

namespace fs = std::filesystem;

std::string errno_text(int err) { return std::generic_category().message(err); }  // strerror, thread-safe

}  // namespace

std::string file_kind(unsigned int mode) {
    if (S_ISDIR(mode)) return "a folder";
    if (S_ISFIFO(mode)) return "a FIFO";
    if (S_ISLNK(mode)) return "a symbolic link";
    if (S_ISCHR(mode)) return "a character device";
    if (S_ISBLK(mode)) return "a block device";
    if (S_ISSOCK(mode)) return "a socket";
    return "not a regular file";
}

namespace {

fs::path folder_of(const fs::path& target) { return target.has_parent_path() ? target.parent_path() : fs::path("."); }

// The temporary's name up to the PID: ".NAME.tmp-". Where that and a 10-digit PID would exceed
// the folder's limit on a name (NAME_MAX, 255 bytes on Linux file systems), NAME is cut and
// followed by "~" and a hash of the whole name, so that one output's temporaries always share a
// prefix that no other output's have.
std::string temporary_prefix(const fs::path& target) {
    std::string name = target.filename().string();
    std::string prefix = "." + name + ".tmp-";
    long name_max = ::pathconf(folder_of(target).c_str(), _PC_NAME_MAX);
    if (name_max <= 0) name_max = 255;
    const size_t pid_digits = 10;
    if (prefix.size() + pid_digits <= size_t(name_max)) return prefix;
    uint64_t hash = 14695981039346656037ull;  // FNV-1a
    for (unsigned char ch : name) hash = (hash ^ ch) * 1099511628211ull;
    char hex[17];
    std::snprintf(hex, sizeof hex, "%016llx", (unsigned long long)hash);
    size_t fixed = std::strlen(".~.tmp-") + 16 + pid_digits;
    size_t keep = size_t(name_max) > fixed ? size_t(name_max) - fixed : 0;
    return "." + name.substr(0, keep) + "~" + hex + ".tmp-";
}

// An OpenEXR output stream on a file descriptor: write errors carry the system's reason (EFBIG
// under a file size limit, ENOSPC, EIO), and one the library swallows (it writes the offset table
// from a destructor that must not throw) is still remembered in `error`.
class FdOStream : public Imf::OStream {
public:
    FdOStream(int fd, const std::string& name) : Imf::OStream(name.c_str()), fd_(fd), name_(name) {}
    // OpenEXR writes a scanline file in pieces of a few kB (the default LUT: 7500 of them), so
    // they are gathered into 1 MiB writes (flush() writes the rest; stage_exr calls it).
    void write(const char c[], int n) override {
        if (buffer_.size() + size_t(n) > kBuffer) flush();
        if (size_t(n) >= kBuffer) {
            write_at(c, size_t(n), pos_);
        } else {
            if (buffer_.empty()) buffer_at_ = pos_;
            buffer_.append(c, size_t(n));
        }
        pos_ += uint64_t(n);
    }
    uint64_t tellp() override { return pos_; }
    void seekp(uint64_t pos) override {
        if (pos != pos_) flush();
        pos_ = pos;
    }
    void flush() {
        if (buffer_.empty()) return;
        write_at(buffer_.data(), buffer_.size(), buffer_at_);
        buffer_.clear();
    }
    std::string error;

private:
    static constexpr size_t kBuffer = size_t(1) << 20;
    void write_at(const char* c, size_t n, uint64_t at) {
        size_t done = 0;
        while (done < n) {
            ssize_t w = ::pwrite(fd_, c + done, n - done, off_t(at + done));
            if (w < 0 && errno == EINTR) continue;
            if (w <= 0) {
                buffer_.clear();  // nothing more is written
                error = name_ + ": " + errno_text(w < 0 ? errno : EIO);
                throw Iex::IoExc(error);
            }
            done += size_t(w);
        }
    }
    int fd_;
    std::string name_;
    uint64_t pos_ = 0, buffer_at_ = 0;
    std::string buffer_;
};

// An OpenEXR input stream on a file descriptor opened by read_lut (which has checked that it is
// a regular file).
class FdIStream : public Imf::IStream {
public:
    FdIStream(int fd, const std::string& name, uint64_t size)
        : Imf::IStream(name.c_str()), fd_(fd), name_(name), size_(size) {}
    FdIStream(const FdIStream&) = delete;  // owns its descriptor
    FdIStream& operator=(const FdIStream&) = delete;
    ~FdIStream() override { ::close(fd_); }
    bool read(char c[], int n) override {
        if (n < 0) throw Iex::InputExc("negative read size");
        size_t done = 0;
        while (done < size_t(n)) {
            ssize_t r = ::pread(fd_, c + done, size_t(n) - done, off_t(pos_ + done));
            if (r < 0 && errno == EINTR) continue;
            if (r < 0) throw Iex::IoExc(name_ + ": " + errno_text(errno));
            if (r == 0) throw Iex::InputExc("Unexpected end of file.");
            done += size_t(r);
        }
        pos_ += uint64_t(n);
        return pos_ < size_;
    }
    uint64_t tellg() override { return pos_; }
    void seekg(uint64_t pos) override { pos_ = pos; }
    uint64_t size() const { return size_; }

private:
    int fd_;
    std::string name_;
    uint64_t size_;
    uint64_t pos_ = 0;
};

uint32_t little_endian_u32(const unsigned char* b) {
    return uint32_t(b[0]) | uint32_t(b[1]) << 8 | uint32_t(b[2]) << 16 | uint32_t(b[3]) << 24;
}

// OpenEXR's readers of most attribute types do not stop where the size field says: a chlist is
// read up to its empty channel name, a box2i is 16 bytes, a stringvector's strings carry their own
// lengths, a preview its own width and height. When such a value disagrees with its size field,
// OpenEXR goes on reading the next attribute somewhere else than the check below did, where it may
// find a size of gigabytes (found by fuzzing: a chlist whose size field was longer than its list,
// then an opaque attribute read as 1.9 GB). So a value must have exactly the length its own
// contents give. Types whose reader uses the size field (string, and any type OpenEXR does not
// know, kept opaque) need nothing more; idmanifest is refused: its reader's layout changed
// between OpenEXR releases and a LUT has no use for it. Returns "" or what is wrong.
std::string value_length_problem(const std::string& type, const std::vector<unsigned char>& v) {
    static const std::map<std::string, size_t> fixed = {{"box2i", 16},
                                                        {"box2f", 16},
                                                        {"chromaticities", 32},
                                                        {"compression", 1},
                                                        {"deepImageState", 1},
                                                        {"double", 8},
                                                        {"envmap", 1},
                                                        {"float", 4},
                                                        {"int", 4},
                                                        {"keycode", 28},
                                                        {"lineOrder", 1},
                                                        {"m33f", 36},
                                                        {"m33d", 72},
                                                        {"m44f", 64},
                                                        {"m44d", 128},
                                                        {"rational", 8},
                                                        {"tiledesc", 9},
                                                        {"timecode", 8},
                                                        {"v2i", 8},
                                                        {"v2f", 8},
                                                        {"v2d", 16},
                                                        {"v3i", 12},
                                                        {"v3f", 12},
                                                        {"v3d", 24}};
    const size_t size = v.size();
    auto length = [&](size_t expected) {
        return expected == size ? std::string()
                                : "has a size field of " + std::to_string(size) + " bytes but its contents take " +
                                      std::to_string(expected);
    };
    if (auto it = fixed.find(type); it != fixed.end()) return length(it->second);
    if (type == "floatvector")
        return size % 4 == 0 ? ""
                             : "has a size field of " + std::to_string(size) + " bytes, not a whole number of floats";
    if (type == "idmanifest") return "is not read: a sparkle LUT has no ID manifest";
    if (type == "chlist") {
        // Channels: a name of 1 to 255 bytes and its NUL, then 16 bytes; an empty name ends the list.
        size_t at = 0;
        for (;;) {
            size_t name = 0;
            while (at + name < size && v[at + name] != 0) ++name;
            if (at + name >= size)
                return "has a channel list that runs past its size field (" + std::to_string(size) + " bytes)";
            if (name == 0) return length(at + 1);
            if (name > 255) return "has a channel name longer than 255 bytes";
            at += name + 1 + 16;
        }
    }
    if (type == "stringvector") {
        // Strings, each a 4-byte length and its bytes, up to the size field.
        size_t at = 0;
        while (at < size) {
            if (size - at < 4) return length(at + 4);
            uint32_t n = little_endian_u32(&v[at]);
            if (n > size - at - 4)
                return "has a string of " + std::to_string(n) + " bytes that runs past its size field";
            at += 4 + n;
        }
        return "";
    }
    if (type == "preview") {
        // Width and height (4 bytes each), then 4 bytes per pixel.
        if (size < 8) return length(8);
        uint64_t w = little_endian_u32(v.data()), h = little_endian_u32(v.data() + 4), pixels = 0;
        if (__builtin_mul_overflow(w, h, &pixels) || pixels > (size - 8) / 4)
            return "has a preview of " + std::to_string(w) + " x " + std::to_string(h) +
                   " pixels, more than its size field (" + std::to_string(size) + " bytes) holds";
        return length(size_t(8 + 4 * pixels));
    }
    return "";
}

// Before OpenEXR reads the header (it allocates what an attribute's size field says) and the
// offset table (as many entries as the data window has blocks): the file is a single-part
// scanline image whose every attribute lies within the file. Returns the version field.
int check_file_structure(FdIStream& in, const std::string& path) {
    unsigned char head[8];
    if (in.size() < 8)
        throw std::runtime_error(path + ": not an OpenEXR file (" + std::to_string(in.size()) + " bytes)");
    in.read(reinterpret_cast<char*>(head), 8);
    if (!Imf::isImfMagic(reinterpret_cast<const char*>(head))) throw std::runtime_error(path + ": not an OpenEXR file");
    int version = int(little_endian_u32(head + 4));
    if (Imf::getVersion(version) != 2 || !Imf::supportsFlags(Imf::getFlags(version)))
        throw std::runtime_error(path + ": OpenEXR version field " + std::to_string(version) + " is not supported");
    if (Imf::isMultiPart(version))
        throw std::runtime_error(path + ": a multi-part OpenEXR file; a sparkle LUT is one single-part scanline "
                                        "image (docs/lut-format.md §1)");
    if (Imf::isNonImage(version))
        throw std::runtime_error(path + ": deep OpenEXR data; a sparkle LUT is one single-part scanline image "
                                        "(docs/lut-format.md §1)");
    if (Imf::isTiled(version))
        throw std::runtime_error(path + ": a tiled OpenEXR image; a sparkle LUT is one single-part scanline "
                                        "image (docs/lut-format.md §1)");
    const size_t max_name = (version & Imf::LONG_NAMES_FLAG) ? 255 : 31;
    auto read_name = [&](const char* what) {
        std::string name;
        for (;;) {
            char ch;
            in.read(&ch, 1);
            if (ch == '\0') return name;
            if (name.size() == max_name)
                throw std::runtime_error(path + ": damaged header: an attribute " + what + " longer than " +
                                         std::to_string(max_name) + " bytes");
            name += ch;
        }
    };
    for (;;) {
        std::string name = read_name("name");
        if (name.empty()) return version;
        std::string type = read_name("type");
        unsigned char size_bytes[4];
        in.read(reinterpret_cast<char*>(size_bytes), 4);
        int32_t size = int32_t(little_endian_u32(size_bytes));
        if (size < 0 || uint64_t(size) > in.size() - in.tellg())
            throw std::runtime_error(path + ": damaged header: attribute " + name + " claims " + std::to_string(size) +
                                     " bytes, beyond the end of the file (" + std::to_string(in.size()) + " bytes)");
        std::vector<unsigned char> value(static_cast<size_t>(size));  // within the file
        if (size > 0) in.read(reinterpret_cast<char*>(value.data()), size);
        std::string problem = value_length_problem(type, value);
        if (!problem.empty())
            throw std::runtime_error(path + ": damaged header: attribute " + name + " (" + type + ") " + problem);
    }
}

// The most a compressed block of this codec can expand, and its block height in scanlines; 0
// for a codec a LUT is not written with, whose bound is not known here.
struct Codec {
    const char* name;
    int lines;
    uint64_t max_expansion;
};
Codec codec_of(Imf::Compression c) {
    switch (c) {
    case Imf::NO_COMPRESSION: return {"none", 1, 1};
    // OpenEXR's RLE: a run of at most 127 bytes takes 2 bytes.
    case Imf::RLE_COMPRESSION: return {"RLE", 1, 64};
    // zlib's deflate: at most 258 bytes per match of at least 2 bits, 1032-fold.
    case Imf::ZIPS_COMPRESSION: return {"ZIPS", 1, 1032};
    case Imf::ZIP_COMPRESSION: return {"ZIP", 16, 1032};
    default: return {"", 0, 0};
    }
}

// a * b, or a runtime_error when it exceeds `limit` (or size_t).
size_t checked_product(size_t a, size_t b, size_t limit, const std::string& what) {
    size_t r;
    if (__builtin_mul_overflow(a, b, &r) || r > limit) throw std::runtime_error(what);
    return r;
}

// The largest LUT a bake makes (validate(): at most 2^26 texels).
constexpr size_t kMaxTexels = size_t(1) << 26;

// Checks a header OpenEXR has read against the sparkle format and its own configuration;
// returns the configuration. Nothing is allocated for the pixels yet.
void check_header(const Imf::Header& h, const std::string& path, Lut& lut, FdIStream& in, uint64_t table_start) {
    int version = attribute<Imf::IntAttribute>(h, "sparkleFormatVersion", path).value();
    if (version != kLutFormatVersion)
        throw std::runtime_error(
            path + ": LUT format version " + std::to_string(version) + " is not supported (this build reads version " +
            std::to_string(kLutFormatVersion) +
            (version < kLutFormatVersion
                 ? std::string(version < 4
                                   ? ", whose axes are the refracted directions' and whose channels are reduced "
                                     "by the air factors"
                                   : ", whose axes' ranges follow the scene's light and view angles") +
                       ": docs/lut-format.md). Re-bake it with this build: its configuration is the file's "
                       "sparkleConfig "
                       "attribute (`exrheader " +
                       path + "` prints it); save that text as a .toml file and run `sparkle bake --config FILE.toml`"
                 : ")"));
    // The paint and the rest of the bake, from the embedded configuration (for inspect --config
    // and a re-bake): it must be one a bake makes; its every problem is listed.
    const std::string& toml = attribute<Imf::StringAttribute>(h, "sparkleConfig", path).value();
    try {
        lut.config = config_from_toml(toml);
    } catch (const std::exception& e) {
        throw std::runtime_error(path + ": its configuration (attribute sparkleConfig) does not parse: " + e.what());
    }
    auto errors = validate(lut.config);
    if (!errors.empty()) {
        std::string all;
        for (const auto& e : errors) all += "\n  " + e;
        throw std::runtime_error(path + ": its configuration (attribute sparkleConfig) is not one a bake makes:" + all);
    }
    // The grid is the typed attributes' (all a reader needs to size and address the pixels); the
    // configuration must agree with them.
    const std::pair<const char*, int*> grid[] = {{"sparkleThetaHRes", &lut.config.theta_h_res},
                                                 {"sparkleThetaDRes", &lut.config.theta_d_res},
                                                 {"sparklePhiDRes", &lut.config.phi_d_res},
                                                 {"sparkleLevels", &lut.config.levels}};
    for (const auto& [name, field] : grid) {
        int stated = attribute<Imf::IntAttribute>(h, name, path).value();
        if (stated != *field)
            throw std::runtime_error(path + ": attribute " + name + " = " + std::to_string(stated) +
                                     " contradicts its configuration (" + std::to_string(*field) + ")");
        *field = stated;
    }
    const float base_texel = attribute<Imf::FloatAttribute>(h, "sparkleBaseTexel", path).value();
    if (float(lut.config.base_texel) != base_texel)
        throw std::runtime_error(path + ": attribute sparkleBaseTexel = " + format_number(base_texel) +
                                 " contradicts its configuration (" + format_number(lut.config.base_texel) + ")");
    const std::pair<const char*, double> air[] = {{"sparkleResinIndex", lut.config.resin_index},
                                                  {"sparkleThetaHWarp", theta_h_warp(lut.config)},
                                                  {"sparkleThetaHMax", axis_domain(lut.config).theta_h_max},
                                                  {"sparkleThetaDAirMax", axis_domain(lut.config).theta_d_air_max},
                                                  {"sparkleSourceRadius", lut.config.source_diameter * M_PI / 360}};
    for (const auto& [name, want] : air) {
        const float stated = attribute<Imf::FloatAttribute>(h, name, path).value();
        if (stated != float(want))
            throw std::runtime_error(path + ": attribute " + name + " = " + format_number(stated) +
                                     " contradicts its configuration (" + format_number(want) + ")");
    }
    lut.software = attribute<Imf::StringAttribute>(h, "sparkleSoftware", path).value();
    lut.devices = attribute<Imf::StringAttribute>(h, "sparkleDevices", path).value();
    lut.sum_method = attribute<Imf::StringAttribute>(h, "sparkleSumMethod", path).value();
    lut.source_method = attribute<Imf::StringAttribute>(h, "sparkleSourceMethod", path).value();
    // Only a bake that chose its grid (--interp-tolerance) says how.
    if (const auto* search = h.findTypedAttribute<Imf::StringAttribute>("sparkleResolutionSearch"))
        lut.resolution_search = search->value();
    ShapeLaw& law = lut.shape;
    law.rows = attribute<Imf::IntAttribute>(h, "sparkleShapeRows", path).value();
    law.columns = attribute<Imf::IntAttribute>(h, "sparkleShapeColumns", path).value();
    law.log_n_min = attribute<Imf::FloatAttribute>(h, "sparkleShapeLogNMin", path).value();
    law.log_n_step = attribute<Imf::FloatAttribute>(h, "sparkleShapeLogNStep", path).value();
    law.coordinate_min = attribute<Imf::FloatAttribute>(h, "sparkleShapeCoordinateMin", path).value();
    law.coordinate_step = attribute<Imf::FloatAttribute>(h, "sparkleShapeCoordinateStep", path).value();
    law.values = attribute<Imf::FloatVectorAttribute>(h, "sparkleShapeTable", path).value();
    if (law.rows < 1 || law.rows > 65536 || law.columns < 1 || law.columns > 4096 ||
        law.values.size() != size_t(law.rows) * size_t(law.columns) * kQuantileCount)
        throw std::runtime_error(path + ": its shape law (sparkleShapeRows " + std::to_string(law.rows) +
                                 ", sparkleShapeColumns " + std::to_string(law.columns) + ", " +
                                 std::to_string(law.values.size()) +
                                 " values in sparkleShapeTable) is not rows × columns × 20 values with 1 to 65536 "
                                 "rows and 1 to 4096 columns");
    if (!(std::isfinite(law.log_n_min) && law.log_n_step > 0 && std::isfinite(law.log_n_step) &&
          std::isfinite(law.coordinate_min) && law.coordinate_step > 0 && std::isfinite(law.coordinate_step)))
        throw std::runtime_error(path + ": its shape law's axes (sparkleShapeLogNMin, LogNStep, CoordinateMin, "
                                        "CoordinateStep) must be finite with positive steps");
    if (count_non_finite(law.values.data(), law.values.size()) != 0)
        throw std::runtime_error(path + ": its shape law (sparkleShapeTable) holds a value that is not finite");
    lut.light.nodes = attribute<Imf::IntAttribute>(h, "sparkleLightNodes", path).value();
    lut.light.values = attribute<Imf::FloatVectorAttribute>(h, "sparkleLightTable", path).value();
    if (lut.light.nodes < 2 || lut.light.nodes > 65536 || lut.light.values.size() != 2 * size_t(lut.light.nodes))
        throw std::runtime_error(path + ": its light table (sparkleLightNodes " + std::to_string(lut.light.nodes) +
                                 ", " + std::to_string(lut.light.values.size()) +
                                 " values in sparkleLightTable) is not 2 × nodes values with 2 to 65536 nodes");
    for (float x : lut.light.values)
        if (!(x >= 0 && std::isfinite(x)))
            throw std::runtime_error(path + ": its light table (sparkleLightTable) holds " + format_number(x) +
                                     ": ratios of transmittances are finite and not negative");
    const BakeConfig& c = lut.config;
    // Sizes in size_t: validate() bounds them, and so does kMaxTexels, whatever validate allows.
    const std::string too_big = path + ": its grid exceeds the largest LUT (" + std::to_string(kMaxTexels) + " texels)";
    size_t rows = checked_product(checked_product(size_t(c.levels), size_t(c.phi_d_res), kMaxTexels, too_big),
                                  size_t(c.theta_d_res), kMaxTexels, too_big);
    size_t texels = checked_product(rows, size_t(c.theta_h_res), kMaxTexels, too_big);
    if (texels != lut.texel_count()) throw std::logic_error("read_lut: texel count");
    const Imath::Box2i& w = h.dataWindow();
    if (w.min.x != 0 || w.min.y != 0 || int64_t(w.max.x) + 1 != c.theta_h_res || int64_t(w.max.y) + 1 != int64_t(rows))
        throw std::runtime_error(path + ": data window (" + std::to_string(w.min.x) + ", " + std::to_string(w.min.y) +
                                 ")-(" + std::to_string(w.max.x) + ", " + std::to_string(w.max.y) +
                                 ") does not match its configuration: it must be (0, 0)-(" +
                                 std::to_string(c.theta_h_res - 1) + ", " + std::to_string(rows - 1) + ")");
    for (const std::string& name : channel_names()) {
        const Imf::Channel* channel = h.channels().findChannel(name);
        if (!channel || channel->type != Imf::FLOAT || channel->xSampling != 1 || channel->ySampling != 1)
            throw std::runtime_error(path + ": channel " + name + " is missing or not FLOAT (unsubsampled)");
    }
    Codec codec = codec_of(h.compression());
    if (codec.lines == 0)
        throw std::runtime_error(path + ": compression " + std::to_string(int(h.compression())) +
                                 " is not one a sparkle LUT is stored with: allowed ZIP (the writer's), ZIPS, RLE "
                                 "or none (docs/lut-format.md §1)");
    // The offset table: every block must start inside the file.
    size_t blocks = (rows + codec.lines - 1) / codec.lines;
    uint64_t table_end = table_start + 8 * uint64_t(blocks);
    if (table_end > in.size())
        throw std::runtime_error(path + ": truncated: its " + std::to_string(blocks) +
                                 "-entry block offset table ends past the end of the file (" +
                                 std::to_string(in.size()) + " bytes)");
    std::vector<char> table(std::min<size_t>(blocks, 8192) * 8);
    in.seekg(table_start);
    for (size_t first = 0; first < blocks; first += table.size() / 8) {
        size_t count = std::min(blocks - first, table.size() / 8);
        in.read(table.data(), int(count * 8));
        for (size_t i = 0; i < count; ++i) {
            uint64_t offset = 0;
            for (int b = 7; b >= 0; --b) offset = offset << 8 | uint8_t(table[i * 8 + b]);
            if (offset < table_end || offset > in.size() - 8)
                throw std::runtime_error(path + ": truncated or damaged: pixel block " + std::to_string(first + i) +
                                         " is said to start at byte " + std::to_string(offset) +
                                         ", outside the file's blocks (bytes " + std::to_string(table_end) + " to " +
                                         std::to_string(in.size()) + ")");
        }
    }
    // Enough bytes for the pixels: a block of this codec expands at most max_expansion-fold.
    size_t pixel_bytes = texels * kChannelCount * sizeof(float);
    uint64_t payload = in.size() - table_end;
    if (pixel_bytes / codec.max_expansion > payload)
        throw std::runtime_error(path + ": " + std::to_string(in.size()) + " bytes cannot hold its " +
                                 std::to_string(c.theta_h_res) + " x " + std::to_string(rows) + " pixels of " +
                                 std::to_string(kChannelCount) + " FLOAT channels (" + std::to_string(pixel_bytes) +
                                 " bytes; " + codec.name + " expands at most " + std::to_string(codec.max_expansion) +
                                 "-fold): truncated or damaged");
}

}  // namespace

const std::array<double, kQuantileCount>& quantile_levels() {
    static const std::array<double, kQuantileCount> levels = {0.0001, 0.001, 0.01, 0.03,  0.06,  0.1,   0.15,
                                                              0.2,    0.3,   0.4,  0.5,   0.6,   0.7,   0.8,
                                                              0.9,    0.95,  0.98, 0.995, 0.999, 0.9999};
    return levels;
}

double level_footprint(const BakeConfig& c, int level) { return c.base_texel * c.base_texel * std::pow(4.0, level); }

double level_distance(const BakeConfig& c, int level) {
    double side_m = c.base_texel * 1e-3 * std::pow(2.0, level);
    return side_m / (c.pixel_angle / 60.0 * M_PI / 180.0);
}

AxisDomain axis_domain(const BakeConfig& c) {
    const double n = c.resin_index, critical = std::asin(1 / n);
    // The whole hemisphere exactly as before the cut (no round trip through the refraction).
    if (c.scene_light_angle_max >= 90 && c.scene_view_angle_max >= 90) return {critical, M_PI / 2};
    auto refracted = [n](double air_deg) { return std::asin(std::sin(std::min(air_deg, 90.0) * M_PI / 180) / n); };
    const double half = (refracted(c.scene_light_angle_max) + refracted(c.scene_view_angle_max)) / 2;
    return {half, std::asin(std::min(1.0, n * std::sin(half)))};
}

// The smallest exponent of {1, 1.25, …, 2} whose cell at θ_h' = σ is at most σ/8 wide: the
// cell there is p R (σ/R)^{(p−1)/p} / (res − 1) (θ_h' = R u^p, R = θ_h,max). Linear for the
// default 12° tilt spread, squared for narrow laws, which the linear axis would not resolve.
double theta_h_warp(const BakeConfig& c) {
    const double range = axis_domain(c).theta_h_max, sigma = std::min(c.tilt_spread * M_PI / 180, range);
    for (int quarter = 4; quarter < 8; ++quarter) {
        const double p = quarter / 4.0;
        double width = p * range * std::pow(sigma / range, (p - 1) / p) / (c.theta_h_res - 1);
        if (width <= sigma / 8) return p;
    }
    return 2;
}

ref_double::SparkleAxes lut_axes(const BakeConfig& c) {
    const AxisDomain domain = axis_domain(c);
    ref_double::SparkleAxes axes;
    axes.warp = theta_h_warp(c);
    axes.theta_h_max = domain.theta_h_max;
    axes.theta_d_air_max = domain.theta_d_air_max;
    axes.res_theta_h = c.theta_h_res;
    axes.res_theta_d = c.theta_d_res;
    axes.res_phi_d = c.phi_d_res;
    return axes;
}

const std::vector<std::string>& channel_names() {
    static const std::vector<std::string> names = [] {
        std::vector<std::string> n = {"N", "P0"};
        for (const char* layer : {"mean", "sparkle", "var"})
            for (const char* c : {"R", "G", "B"}) n.push_back(std::string(layer) + "." + c);
        for (int q = 0; q < kQuantileCount; ++q) {
            char buf[32];
            std::snprintf(buf, sizeof buf, "quantile.%02d", q);
            n.emplace_back(buf);
        }
        n.emplace_back("method");
        n.emplace_back("source");
        n.emplace_back("shape");
        return n;
    }();
    return names;
}

// Non-finite floats have every exponent bit set: counted with integer operations, which vectorise.
inline bool non_finite_bits(uint32_t bits) { return (bits & 0x7f800000u) == 0x7f800000u; }

size_t count_non_finite(const float* values, size_t count) {
    size_t found = 0;
    for (size_t i = 0; i < count; ++i) {
        uint32_t bits;
        std::memcpy(&bits, values + i, 4);
        found += non_finite_bits(bits);
    }
    return found;
}

size_t copy_counting_non_finite(const float* from, size_t count, float* to) {
    size_t found = 0;
    for (size_t i = 0; i < count; ++i) {
        uint32_t bits;
        std::memcpy(&bits, from + i, 4);
        std::memcpy(to + i, &bits, 4);
        found += non_finite_bits(bits);
    }
    return found;
}

NonFiniteValues find_non_finite(const Lut& lut) {
    NonFiniteValues found;
    const size_t n = lut.data.size(), plane = lut.texel_count();
    const int workers = int(std::clamp<size_t>(n >> 22, 1, std::max(1u, std::thread::hardware_concurrency())));
    std::vector<size_t> counts(workers, 0);
    std::vector<std::thread> threads;
    for (int w = 1; w < workers; ++w)
        threads.emplace_back([&, w] {
            counts[w] = count_non_finite(lut.data.data() + n * w / workers, n * (w + 1) / workers - n * w / workers);
        });
    counts[0] = count_non_finite(lut.data.data(), n / workers);
    for (auto& t : threads) t.join();
    for (size_t c : counts) found.count += c;
    if (found.count == 0) return found;
    for (size_t i = 0; i < n; ++i)
        if (!std::isfinite(lut.data[i])) {
            found.channel = int(plane ? i / plane : 0);
            found.texel = plane ? i % plane : 0;
            found.value = lut.data[i];
            break;
        }
    return found;
}

std::string describe_texel(const Lut& lut, size_t texel) {
    const BakeConfig& c = lut.config;
    size_t i = texel % c.theta_h_res, rest = texel / c.theta_h_res;
    size_t j = rest % c.theta_d_res;
    rest /= c.theta_d_res;
    size_t k = rest % c.phi_d_res, level = rest / c.phi_d_res;
    return "level " + std::to_string(level) + ", phi_d " + std::to_string(k) + ", theta_d " + std::to_string(j) +
           ", theta_h " + std::to_string(i);
}

const char* compression_name(LutCompression compression) {
    switch (compression) {
    case LutCompression::Zip: return "zip";
    case LutCompression::Zips: return "zips";
    case LutCompression::Rle: return "rle";
    case LutCompression::None: return "none";
    }
    return "zip";
}

LutCompression compression_from_name(const std::string& name) {
    for (LutCompression c : {LutCompression::Zip, LutCompression::Zips, LutCompression::Rle, LutCompression::None})
        if (name == compression_name(c)) return c;
    throw std::invalid_argument("--compression = " + name +
                                " is not a codec a LUT is written with: allowed zip, zips, "
                                "rle, none");
}

namespace {
Imf::Compression exr_compression(LutCompression compression) {
    switch (compression) {
    case LutCompression::Zip: return Imf::ZIP_COMPRESSION;
    case LutCompression::Zips: return Imf::ZIPS_COMPRESSION;
    case LutCompression::Rle: return Imf::RLE_COMPRESSION;
    case LutCompression::None: return Imf::NO_COMPRESSION;
    }
    return Imf::ZIP_COMPRESSION;
}
}  // namespace

void write_lut(const std::string& path, const Lut& lut, const std::atomic<bool>* cancel,
               const std::function<void(double)>& progress, LutCompression compression) {
    const BakeConfig& c = lut.config;
    int width = c.theta_h_res;
    int height = c.levels * c.phi_d_res * c.theta_d_res;
    if (lut.data.size() != lut.texel_count() * channel_names().size())
        throw std::logic_error("write_lut: data size does not match the configuration");
    // What read_lut will refuse is not written: a header whose configuration reads back to another
    // one (or not at all), or a non-finite value.
    std::string round_trip = toml_round_trip_problem(c);
    if (!round_trip.empty())
        throw std::runtime_error("cannot write " + path + ": the LUT's configuration is not stored faithfully: " +
                                 round_trip + "; nothing was written");
    NonFiniteValues bad = find_non_finite(lut);
    if (bad.count)
        throw std::runtime_error(
            "cannot write " + path + ": channel " + channel_names()[bad.channel] + " = " + format_number(bad.value) +
            " at texel " + std::to_string(bad.texel) + " (" + describe_texel(lut, bad.texel) + ")" +
            (bad.count > 1 ? ", and " + std::to_string(bad.count - 1) + " more non-finite values" : "") +
            ": a LUT holds finite values only; nothing was written");

    Imf::Header header(width, height);
    header.compression() = exr_compression(compression);
    for (const std::string& name : channel_names()) header.channels().insert(name, Imf::Channel(Imf::FLOAT));
    detail::insert_sparkle_attributes(header, lut);

    Imf::FrameBuffer frame;
    size_t plane = lut.texel_count();
    for (size_t ch = 0; ch < channel_names().size(); ++ch) {
        char* base = (char*)(lut.data.data() + ch * plane);
        frame.insert(channel_names()[ch], Imf::Slice(Imf::FLOAT, base, sizeof(float), sizeof(float) * width));
    }

    commit_staged(stage_exr(path, header, frame, height, cancel, progress), path);
}

namespace detail {

void insert_sparkle_attributes(Imf::Header& header, const Lut& lut) {
    const BakeConfig& c = lut.config;
    std::vector<float> footprints, distances, levels;
    std::ostringstream level_text;
    for (int k = 0; k < c.levels; ++k) {
        footprints.push_back(float(level_footprint(c, k)));
        distances.push_back(float(level_distance(c, k)));
        level_text << "level " << k << ": footprint " << format_number(footprints.back()) << " mm^2, distance "
                   << format_number(distances.back()) << " m; ";
    }
    for (double q : quantile_levels()) levels.push_back(float(q));
    header.insert("sparkleFormatVersion", Imf::IntAttribute(kLutFormatVersion));
    header.insert("sparkleSoftware", Imf::StringAttribute(lut.software));
    header.insert("sparkleDevices", Imf::StringAttribute(lut.devices));
    header.insert("sparkleSumMethod", Imf::StringAttribute(lut.sum_method));
    header.insert("sparkleThetaHRes", Imf::IntAttribute(c.theta_h_res));
    header.insert("sparkleThetaDRes", Imf::IntAttribute(c.theta_d_res));
    header.insert("sparklePhiDRes", Imf::IntAttribute(c.phi_d_res));
    header.insert("sparkleLevels", Imf::IntAttribute(c.levels));
    header.insert("sparkleAxes", Imf::StringAttribute(kAxes));
    header.insert("sparkleUnits", Imf::StringAttribute(kUnits));
    header.insert("sparkleBaseFootprint", Imf::FloatAttribute(footprints[0]));
    header.insert("sparkleBaseTexel", Imf::FloatAttribute(float(c.base_texel)));
    header.insert("sparkleResinIndex", Imf::FloatAttribute(float(c.resin_index)));
    header.insert("sparkleThetaHWarp", Imf::FloatAttribute(float(theta_h_warp(c))));
    header.insert("sparkleThetaHMax", Imf::FloatAttribute(float(axis_domain(c).theta_h_max)));
    header.insert("sparkleThetaDAirMax", Imf::FloatAttribute(float(axis_domain(c).theta_d_air_max)));
    header.insert("sparkleSourceRadius", Imf::FloatAttribute(float(c.source_diameter * M_PI / 360)));
    header.insert("sparklePixelAngleArcmin", Imf::FloatAttribute(float(c.pixel_angle)));
    header.insert("sparkleFootprints", Imf::FloatVectorAttribute(footprints));
    header.insert("sparkleDistances", Imf::FloatVectorAttribute(distances));
    header.insert("sparkleLevelsText", Imf::StringAttribute(level_text.str()));
    header.insert("sparkleQuantileLevels", Imf::FloatVectorAttribute(levels));
    header.insert("sparkleQuantileLevelsText", Imf::StringAttribute(join(levels)));
    header.insert("sparkleConfig", Imf::StringAttribute(to_toml(c)));
    header.insert("sparkleSourceMethod", Imf::StringAttribute(lut.source_method));
    if (!lut.resolution_search.empty())
        header.insert("sparkleResolutionSearch", Imf::StringAttribute(lut.resolution_search));
    const ShapeLaw& law = lut.shape;
    if (law.rows < 1 || law.columns < 1 || law.values.size() != size_t(law.rows) * law.columns * kQuantileCount)
        throw std::logic_error("write_lut: the LUT has no shape law");
    header.insert("sparkleShapeRows", Imf::IntAttribute(law.rows));
    header.insert("sparkleShapeColumns", Imf::IntAttribute(law.columns));
    header.insert("sparkleShapeLogNMin", Imf::FloatAttribute(law.log_n_min));
    header.insert("sparkleShapeLogNStep", Imf::FloatAttribute(law.log_n_step));
    header.insert("sparkleShapeCoordinateMin", Imf::FloatAttribute(law.coordinate_min));
    header.insert("sparkleShapeCoordinateStep", Imf::FloatAttribute(law.coordinate_step));
    header.insert("sparkleShapeTable", Imf::FloatVectorAttribute(law.values));
    if (lut.light.nodes < 2 || lut.light.values.size() != 2 * size_t(lut.light.nodes))
        throw std::logic_error("write_lut: the LUT has no light table");
    header.insert("sparkleLightNodes", Imf::IntAttribute(lut.light.nodes));
    header.insert("sparkleLightTable", Imf::FloatVectorAttribute(lut.light.values));
}

// The target must not exist or be a regular file: rename() would replace a FIFO, a device node
// or a symbolic link (not the file it points to) with the new file.
void check_target(const std::string& path, const std::string& what) {
    struct stat st;
    if (::lstat(path.c_str(), &st) != 0) {
        if (errno == ENOENT) return;
        throw std::runtime_error("cannot write " + path + ": " + errno_text(errno));
    }
    if (!S_ISREG(st.st_mode))
        throw std::runtime_error(path + " exists and is " + file_kind(st.st_mode) + ", not a regular file: " + what +
                                 " only replaces a regular file");
}

namespace {

// A new temporary of `path`, opened for writing. O_EXCL: never through a link or over another
// file planted at the name. One that exists has our PID in its name, so it is a dead process's
// leftover.
int create_temporary(const std::string& path, std::string& temp) {
    remove_stale_temporaries(path);
    temp = lut_temporary_path(path, getpid());
    int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0 && errno == EEXIST) {
        struct stat st;
        if (::lstat(temp.c_str(), &st) == 0 && S_ISREG(st.st_mode)) ::unlink(temp.c_str());
        fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    }
    if (fd < 0) throw std::runtime_error("cannot create the temporary file " + temp + ": " + errno_text(errno));
    return fd;
}

// Errors a file system reports late (delayed allocation: ENOSPC, EDQUOT, EIO) come here, before
// the rename, not after the old file is gone.
void sync_and_close(int& fd, const std::string& temp) {
    if (::fsync(fd) != 0) throw std::runtime_error(temp + ": " + errno_text(errno));
    int closed = ::close(fd);
    fd = -1;
    if (closed != 0) throw std::runtime_error(temp + ": " + errno_text(errno));
}

}  // namespace

std::string stage_exr(const std::string& path, const Imf::Header& header, const Imf::FrameBuffer& frame, int height,
                      const std::atomic<bool>* cancel, const std::function<void(double)>& progress) {
    // ZIP compression dominates writing large files; OpenEXR compresses blocks on its thread pool.
    static const bool threads_set = [] {
        Imf::setGlobalThreadCount(int(std::max(1u, std::thread::hardware_concurrency())));
        return true;
    }();
    (void)threads_set;
    check_target(path);
    std::string temp;
    int fd = create_temporary(path, temp);
    try {
        FdOStream stream(fd, temp);
        {
            Imf::OutputFile file(stream, header);
            file.setFrameBuffer(frame);
            // Blocks of 256 rows (16 ZIP blocks for the thread pool): a cancel request is seen
            // within one block.
            for (int y = 0; y < height; y += 256) {
                if (cancel && *cancel) throw LutWriteCancelled();
                file.writePixels(std::min(256, height - y));
                if (progress) progress(double(std::min(height, y + 256)) / height);
            }
        }
        if (stream.error.empty()) stream.flush();  // what the destructor's offset table left buffered
        if (!stream.error.empty()) throw std::runtime_error(stream.error);
        sync_and_close(fd, temp);
        if (cancel && *cancel) throw LutWriteCancelled();
    } catch (...) {
        if (fd >= 0) ::close(fd);
        ::unlink(temp.c_str());
        throw;
    }
    return temp;
}

std::string stage_bytes(const std::string& path, const std::string& bytes) {
    check_target(path, "a file");
    std::string temp;
    int fd = create_temporary(path, temp);
    try {
        size_t done = 0;
        while (done < bytes.size()) {
            ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
            if (w < 0 && errno == EINTR) continue;
            if (w <= 0) throw std::runtime_error(temp + ": " + errno_text(w < 0 ? errno : EIO));
            done += size_t(w);
        }
        sync_and_close(fd, temp);
    } catch (...) {
        if (fd >= 0) ::close(fd);
        ::unlink(temp.c_str());
        throw;
    }
    return temp;
}

void commit_staged(const std::string& temp, const std::string& path, const std::string& what) {
    try {
        check_target(path, what);
        if (::rename(temp.c_str(), path.c_str()) != 0)
            throw std::runtime_error("cannot rename " + temp + " to " + path + ": " + errno_text(errno));
    } catch (...) {
        ::unlink(temp.c_str());
        throw;
    }
}

}  // namespace detail

std::string lut_temporary_path(const std::string& path, long pid) {
    fs::path target(path);
    return (folder_of(target) / (temporary_prefix(target) + std::to_string(pid))).string();
}

size_t remove_stale_temporaries(const std::string& path) {
    fs::path target(path);
    std::string prefix = temporary_prefix(target);
    size_t removed = 0;
    std::error_code ec;
    for (fs::directory_iterator it(folder_of(target), ec), end; !ec && it != end; it.increment(ec)) {
        std::string name = it->path().filename().string();
        if (name.compare(0, prefix.size(), prefix) != 0) continue;
        std::string digits = name.substr(prefix.size());
        if (digits.empty() || digits.size() > 10 || digits.find_first_not_of("0123456789") != std::string::npos)
            continue;
        long long pid = std::stoll(digits);
        if (pid <= 0 || pid > INT_MAX || pid == getpid()) continue;
        // Only where the writer is gone: EPERM means it runs under another user.
        if (::kill(pid_t(pid), 0) == 0 || errno != ESRCH) continue;
        struct stat st;
        if (::lstat(it->path().c_str(), &st) != 0 || !S_ISREG(st.st_mode)) continue;
        if (::unlink(it->path().c_str()) == 0) ++removed;
    }
    return removed;
}

Lut read_lut(const std::string& path, const std::atomic<bool>* cancel) {
    // O_NONBLOCK: opening a FIFO does not wait for a writer; it is then refused below.
    int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) throw std::runtime_error(path + ": cannot open: " + errno_text(errno));
    struct stat st;
    if (::fstat(fd, &st) != 0) {
        int err = errno;
        ::close(fd);
        throw std::runtime_error(path + ": " + errno_text(err));
    }
    if (!S_ISREG(st.st_mode)) {
        ::close(fd);
        throw std::runtime_error(path + " is " + file_kind(st.st_mode) +
                                 ", not a regular file: a LUT is read from a regular file");
    }
    FdIStream in(fd, path, uint64_t(st.st_size));
    Lut lut;
    try {
        int version = check_file_structure(in, path);
        uint64_t header_end = in.tellg();
        Imf::Header h;
        in.seekg(8);
        h.readFrom(in, version);
        if (in.tellg() != header_end) throw std::runtime_error(path + ": damaged header");
        check_header(h, path, lut, in, header_end);
        in.seekg(0);
        Imf::InputFile file(in);
        if (!file.isComplete()) throw std::runtime_error(path + ": incomplete: pixel blocks are missing");
        size_t plane = lut.texel_count();
        try {
            lut.data.resize(plane * channel_names().size());  // every value is read below
        } catch (const std::bad_alloc&) {
            throw std::runtime_error(path + ": not enough memory for its " +
                                     format_number(plane * channel_names().size() * 4.0 / (1 << 30)) +
                                     " GiB of pixels");
        }
        const int width = lut.config.theta_h_res, height = int(plane / width);
        Imf::FrameBuffer frame;
        for (size_t ch = 0; ch < channel_names().size(); ++ch)
            frame.insert(channel_names()[ch], Imf::Slice(Imf::FLOAT, (char*)(lut.data.data() + ch * plane),
                                                         sizeof(float), sizeof(float) * width));
        file.setFrameBuffer(frame);
        for (int y = 0; y < height; y += 256) {
            if (cancel && *cancel) throw LutReadCancelled();
            file.readPixels(y, std::min(height, y + 256) - 1);
        }
    } catch (const LutReadCancelled&) {
        throw;
    } catch (const std::runtime_error&) {
        throw;
    } catch (const std::exception& e) {
        // OpenEXR's own (Iex) exceptions and std::invalid_argument: read_lut throws runtime_error.
        std::string what = e.what();
        throw std::runtime_error(what.find(path) == std::string::npos ? path + ": " + what : what);
    }
    return lut;
}

}  // namespace sparkle
