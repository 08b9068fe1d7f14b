// SPDX-License-Identifier: Apache-2.0
// Files of the bake's caches on disk (the simulated visible fractions, the shape and light tables):
// a magic line, the key they were written for, a payload, and a checksum. They are only caches: a
// file that is missing, short, corrupt, from another version or for another key reads as absent
// (and is replaced when the value is computed again), and a directory that cannot be written only
// means that nothing is kept.
#pragma once
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace sparkle {

// $SPARKLE_CACHE_DIR if set ("none": no cache, the empty string), else $XDG_CACHE_HOME/sparkle,
// else $HOME/.cache/sparkle, else no cache.
std::string cache_dir();

// The file of `key` in `dir`: dir/<kind>-<64-bit FNV-1a of the key, hex>.bin.
std::string cache_file_path(const std::string& dir, const std::string& kind, const std::string& key);

// 64-bit FNV-1a of `bytes`, as 16 hex digits: a key's digest of content too long to hold whole.
std::string content_hash(const std::string& bytes);

// The payload of `path` when it holds a whole, checksummed file written with `magic` for exactly
// `key`; false otherwise. Files over 64 MiB are refused.
bool read_cache_file(const std::string& path, const std::string& magic, const std::string& key, std::string& payload);

// Writes magic, key, payload and checksum next to `path` and renames it there (a name of its own
// per writer), creating the directories on the way; false (and nothing left behind) where it cannot.
bool write_cache_file(const std::string& path, const std::string& magic, const std::string& key,
                      const std::string& payload);

// The GNU build ID, as hex, of the module (executable or shared library) whose loaded segments
// hold `address`; empty where the toolchain wrote none.
std::string module_build_id(const void* address);

// The build ID of the module this library is linked into, joined by that of the format library
// where that is another module; empty where either has none. A cache of values that depend on the
// code itself keys by it, so that any other build computes them again.
std::string code_build_id();

// A payload in the machine's own byte order (a cache is not moved between machines).
class PayloadWriter {
public:
    template <class T>
    void put(const T& value) {
        bytes_.append(reinterpret_cast<const char*>(&value), sizeof value);
    }
    template <class T>
    void put_vector(const std::vector<T>& values) {
        put(uint64_t(values.size()));
        if (!values.empty()) bytes_.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
    }
    const std::string& bytes() const { return bytes_; }

private:
    std::string bytes_;
};

class PayloadReader {
public:
    explicit PayloadReader(const std::string& bytes) : bytes_(bytes) {}
    template <class T>
    bool get(T& value) {
        if (bytes_.size() - at_ < sizeof value) return false;
        std::memcpy(&value, bytes_.data() + at_, sizeof value);
        at_ += sizeof value;
        return true;
    }
    // `count` values.
    template <class T>
    bool get_vector(std::vector<T>& values, size_t count) {
        if ((bytes_.size() - at_) / sizeof(T) < count) return false;
        values.resize(count);
        if (count > 0) std::memcpy(values.data(), bytes_.data() + at_, count * sizeof(T));  // data() may be null
        at_ += count * sizeof(T);
        return true;
    }
    // As put_vector wrote them: their count first, refused above count_max.
    template <class T>
    bool get_counted_vector(std::vector<T>& values, uint64_t count_max) {
        uint64_t count = 0;
        return get(count) && count <= count_max && get_vector(values, size_t(count));
    }
    bool done() const { return at_ == bytes_.size(); }

private:
    const std::string& bytes_;
    size_t at_ = 0;
};

}  // namespace sparkle
