// SPDX-License-Identifier: Apache-2.0
#include "sparkle/visible_fraction_store.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <vector>

namespace sparkle {
namespace {

constexpr char kMagic[] = "sparkle visible-fraction table 1\n";
constexpr size_t kLargest = size_t(64) << 20;  // no table of the bake's sizes comes near 64 MiB

uint64_t fnv1a(const void* data, size_t size, uint64_t hash = 0xcbf29ce484222325ull) {
    const unsigned char* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < size; ++i) hash = (hash ^ p[i]) * 0x100000001b3ull;
    return hash;
}

template <class T>
void put(std::string& out, const T& value) {
    out.append(reinterpret_cast<const char*>(&value), sizeof value);
}

class Reader {
public:
    Reader(const std::string& bytes, size_t at) : bytes_(bytes), at_(at) {}
    template <class T>
    bool get(T& value) {
        if (bytes_.size() - at_ < sizeof value) return false;
        std::memcpy(&value, bytes_.data() + at_, sizeof value);
        at_ += sizeof value;
        return true;
    }
    bool get(std::vector<double>& values, size_t count) {
        if ((bytes_.size() - at_) / sizeof(double) < count) return false;
        values.resize(count);
        std::memcpy(values.data(), bytes_.data() + at_, count * sizeof(double));
        at_ += count * sizeof(double);
        return true;
    }
    size_t at() const { return at_; }

private:
    const std::string& bytes_;
    size_t at_;
};

bool make_directories(const std::string& dir) {
    for (size_t slash = 1; slash <= dir.size(); ++slash) {
        if (slash < dir.size() && dir[slash] != '/') continue;
        std::string part = dir.substr(0, slash);
        if (mkdir(part.c_str(), 0755) != 0 && errno != EEXIST) return false;
    }
    struct stat st;
    return stat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

}  // namespace

std::string visible_fraction_cache_dir() {
    if (const char* dir = std::getenv("SPARKLE_CACHE_DIR")) return std::string(dir) == "none" ? "" : dir;
    if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && xdg[0] == '/') return std::string(xdg) + "/sparkle";
    if (const char* home = std::getenv("HOME"); home && home[0] == '/') return std::string(home) + "/.cache/sparkle";
    return "";
}

std::string visible_fraction_cache_path(const std::string& dir, const std::string& key) {
    char name[64];
    std::snprintf(name, sizeof name, "visible-fraction-%016llx.bin",
                  static_cast<unsigned long long>(fnv1a(key.data(), key.size())));
    return dir + "/" + name;
}

bool read_visible_fraction_table(const std::string& path, const std::string& key, VisibleFractionTable& table) {
    FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return false;
    std::string bytes;
    char buffer[65536];
    size_t got;
    while ((got = std::fread(buffer, 1, sizeof buffer, f)) > 0 && bytes.size() <= kLargest) bytes.append(buffer, got);
    std::fclose(f);
    const std::string head = std::string(kMagic) + key + "\n";
    if (bytes.size() > kLargest || bytes.size() < head.size() + sizeof(uint64_t) ||
        bytes.compare(0, head.size(), head) != 0)
        return false;
    uint64_t stored;
    std::memcpy(&stored, bytes.data() + bytes.size() - sizeof stored, sizeof stored);
    if (stored != fnv1a(bytes.data(), bytes.size() - sizeof stored)) return false;
    bytes.resize(bytes.size() - sizeof stored);
    Reader in(bytes, head.size());
    int32_t nodes, classes, points, flakes;
    VisibleFractionTable t;
    if (!in.get(nodes) || !in.get(classes) || !in.get(points) || !in.get(flakes) || !in.get(t.sampling_error))
        return false;
    if (nodes < 1 || nodes > 4096 || classes < 1 || classes > kVisibleFractionClasses || points < 1 || points > 64 ||
        flakes < 1)
        return false;
    t.flakes = flakes;
    t.points = points;
    t.classes = classes;
    if (!in.get(t.separation, nodes) || !in.get(t.hidden, nodes) || !in.get(t.ratio, nodes) || !in.get(t.mean, nodes) ||
        !in.get(t.histogram, size_t(nodes) * classes * points) || in.at() != bytes.size())
        return false;
    for (const auto* v : {&t.separation, &t.hidden, &t.ratio, &t.mean, &t.histogram})
        for (double x : *v)
            if (!std::isfinite(x) || x < 0) return false;
    table = std::move(t);
    return true;
}

bool write_visible_fraction_table(const std::string& path, const std::string& key, const VisibleFractionTable& t) {
    size_t slash = path.rfind('/');
    if (slash == std::string::npos || !make_directories(path.substr(0, slash))) return false;
    std::string bytes = std::string(kMagic) + key + "\n";
    put(bytes, int32_t(t.separation.size()));
    put(bytes, int32_t(t.classes));
    put(bytes, int32_t(t.points));
    put(bytes, int32_t(t.flakes));
    put(bytes, t.sampling_error);
    for (const auto* v : {&t.separation, &t.hidden, &t.ratio, &t.mean, &t.histogram})
        bytes.append(reinterpret_cast<const char*>(v->data()), v->size() * sizeof(double));
    put(bytes, fnv1a(bytes.data(), bytes.size()));
    // A name of its own per writer, so that two bakes of one paint never write into one file.
    std::random_device entropy;
    char suffix[48];
    std::snprintf(suffix, sizeof suffix, ".tmp.%ld.%08x", long(getpid()), unsigned(entropy()));
    const std::string temporary = path + suffix;
    int fd = open(temporary.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0) return false;
    size_t written = 0;
    while (written < bytes.size()) {
        ssize_t n = write(fd, bytes.data() + written, bytes.size() - written);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        written += size_t(n);
    }
    bool ok = written == bytes.size();
    ok = close(fd) == 0 && ok;
    if (ok) ok = std::rename(temporary.c_str(), path.c_str()) == 0;
    if (!ok) unlink(temporary.c_str());
    return ok;
}

}  // namespace sparkle
