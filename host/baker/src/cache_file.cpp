// SPDX-License-Identifier: Apache-2.0
#include "sparkle/cache_file.hpp"

#include "sparkle/lut.hpp"

#include <elf.h>
#include <fcntl.h>
#include <link.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <chrono>
#include <functional>
#include <random>
#include <thread>

namespace sparkle {
namespace {

constexpr size_t kLargest = size_t(64) << 20;  // no cached value of the bake's sizes comes near 64 MiB

uint64_t fnv1a(const void* data, size_t size, uint64_t hash = 0xcbf29ce484222325ull) {
    const unsigned char* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < size; ++i) hash = (hash ^ p[i]) * 0x100000001b3ull;
    return hash;
}

bool make_directories(const std::string& dir) {
    for (size_t slash = 1; slash <= dir.size(); ++slash) {
        if (slash < dir.size() && dir[slash] != '/') continue;
        std::string part = dir.substr(0, slash);
        if (mkdir(part.c_str(), 0755) != 0 && errno != EEXIST) return false;
    }
    struct stat st;
    return stat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

// dl_iterate_phdr's visitor: the build ID note of the module whose loaded segments hold `address`.
struct BuildIdSearch {
    uintptr_t address = 0;
    std::string hex;
};
int find_build_id(struct dl_phdr_info* info, size_t /*size*/, void* data) {
    auto* search = static_cast<BuildIdSearch*>(data);
    bool holds = false;
    for (int i = 0; i < info->dlpi_phnum && !holds; ++i) {
        const auto& ph = info->dlpi_phdr[i];
        const uintptr_t start = info->dlpi_addr + ph.p_vaddr;
        holds = ph.p_type == PT_LOAD && search->address >= start && search->address < start + ph.p_memsz;
    }
    if (!holds) return 0;
    for (int i = 0; i < info->dlpi_phnum; ++i) {
        const auto& ph = info->dlpi_phdr[i];
        if (ph.p_type != PT_NOTE) continue;
        // NOLINTNEXTLINE(performance-no-int-to-ptr): the loader hands the module's base as an integer
        const char* at = reinterpret_cast<const char*>(info->dlpi_addr + ph.p_vaddr);
        const char* end = at + ph.p_memsz;
        // Each note: its header, then the name and the descriptor, each padded to 4 bytes.
        while (at + sizeof(ElfW(Nhdr)) <= end) {
            const auto* note = reinterpret_cast<const ElfW(Nhdr)*>(at);
            const char* name = at + sizeof(ElfW(Nhdr));
            const unsigned char* desc = reinterpret_cast<const unsigned char*>(name + ((note->n_namesz + 3) & ~3u));
            if (note->n_type == NT_GNU_BUILD_ID && note->n_namesz == 4 && std::memcmp(name, "GNU", 4) == 0) {
                char byte[3];
                for (unsigned k = 0; k < note->n_descsz; ++k) {
                    std::snprintf(byte, sizeof byte, "%02x", desc[k]);
                    search->hex += byte;
                }
                return 1;
            }
            at = reinterpret_cast<const char*>(desc) + ((note->n_descsz + 3) & ~3u);
        }
    }
    return 1;  // the module, without a build ID
}

}  // namespace

std::string cache_dir() {
    if (const char* dir = std::getenv("SPARKLE_CACHE_DIR")) return std::string(dir) == "none" ? "" : dir;
    if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && xdg[0] == '/') return std::string(xdg) + "/sparkle";
    if (const char* home = std::getenv("HOME"); home && home[0] == '/') return std::string(home) + "/.cache/sparkle";
    return "";
}

std::string content_hash(const std::string& bytes) {
    char hex[24];
    std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(fnv1a(bytes.data(), bytes.size())));
    return hex;
}

std::string cache_file_path(const std::string& dir, const std::string& kind, const std::string& key) {
    char name[48];
    std::snprintf(name, sizeof name, "-%016llx.bin", static_cast<unsigned long long>(fnv1a(key.data(), key.size())));
    return dir + "/" + kind + name;
}

bool read_cache_file(const std::string& path, const std::string& magic, const std::string& key, std::string& payload) {
    FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return false;
    std::string bytes;
    char buffer[65536];
    size_t got;
    while ((got = std::fread(buffer, 1, sizeof buffer, f)) > 0 && bytes.size() <= kLargest) bytes.append(buffer, got);
    std::fclose(f);
    const std::string head = magic + key + "\n";
    if (bytes.size() > kLargest || bytes.size() < head.size() + sizeof(uint64_t) ||
        bytes.compare(0, head.size(), head) != 0)
        return false;
    uint64_t stored;
    std::memcpy(&stored, bytes.data() + bytes.size() - sizeof stored, sizeof stored);
    if (stored != fnv1a(bytes.data(), bytes.size() - sizeof stored)) return false;
    payload = bytes.substr(head.size(), bytes.size() - sizeof stored - head.size());
    return true;
}

bool write_cache_file(const std::string& path, const std::string& magic, const std::string& key,
                      const std::string& payload) {
    size_t slash = path.rfind('/');
    if (magic.size() + key.size() + payload.size() + 9 > kLargest) return false;  // it would never be read
    if (slash == std::string::npos || !make_directories(path.substr(0, slash))) return false;
    std::string bytes = magic + key + "\n" + payload;
    const uint64_t sum = fnv1a(bytes.data(), bytes.size());
    bytes.append(reinterpret_cast<const char*>(&sum), sizeof sum);
    // A name of its own per writer, so that two bakes of one paint never write into one file.
    unsigned salt;
    try {
        salt = std::random_device{}();
    } catch (const std::exception&) {  // no entropy source: the clock and the thread distinguish
        salt = unsigned(std::chrono::steady_clock::now().time_since_epoch().count()) ^
               unsigned(std::hash<std::thread::id>{}(std::this_thread::get_id()));
    }
    char suffix[48];
    std::snprintf(suffix, sizeof suffix, ".tmp.%ld.%08x", long(getpid()), salt);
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

std::string module_build_id(const void* address) {
    BuildIdSearch search;
    search.address = reinterpret_cast<uintptr_t>(address);
    dl_iterate_phdr(find_build_id, &search);
    return search.hex;
}

std::string code_build_id() {
    // This library's, and the format library's where it is another module (shared builds): the
    // tables depend on both (the axes, the levels' footprints, the quantile levels).
    static const std::string id = [] {
        const std::string own = module_build_id(reinterpret_cast<const void*>(&find_build_id));
        const std::string format = module_build_id(reinterpret_cast<const void*>(&quantile_levels));
        if (own.empty() || format.empty()) return std::string();
        return format == own ? own : own + "+" + format;
    }();
    return id;
}

}  // namespace sparkle
