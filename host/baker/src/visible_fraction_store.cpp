// SPDX-License-Identifier: Apache-2.0
#include "sparkle/visible_fraction_store.hpp"

#include <cmath>
#include <cstdint>

#include "sparkle/cache_file.hpp"

namespace sparkle {
namespace {

constexpr char kMagic[] = "sparkle visible-fraction table 1\n";

}  // namespace

std::string visible_fraction_cache_dir() { return cache_dir(); }

std::string visible_fraction_cache_path(const std::string& dir, const std::string& key) {
    return cache_file_path(dir, "visible-fraction", key);
}

bool read_visible_fraction_table(const std::string& path, const std::string& key, VisibleFractionTable& table) {
    std::string payload;
    if (!read_cache_file(path, kMagic, key, payload)) return false;
    PayloadReader in(payload);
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
    if (!in.get_vector(t.separation, nodes) || !in.get_vector(t.hidden, nodes) || !in.get_vector(t.ratio, nodes) ||
        !in.get_vector(t.mean, nodes) || !in.get_vector(t.histogram, size_t(nodes) * classes * points) || !in.done())
        return false;
    for (const auto* v : {&t.separation, &t.hidden, &t.ratio, &t.mean, &t.histogram})
        for (double x : *v)
            if (!std::isfinite(x) || x < 0) return false;
    table = std::move(t);
    return true;
}

bool write_visible_fraction_table(const std::string& path, const std::string& key, const VisibleFractionTable& t) {
    PayloadWriter out;
    out.put(int32_t(t.separation.size()));
    out.put(int32_t(t.classes));
    out.put(int32_t(t.points));
    out.put(int32_t(t.flakes));
    out.put(t.sampling_error);
    std::string payload = out.bytes();
    for (const auto* v : {&t.separation, &t.hidden, &t.ratio, &t.mean, &t.histogram})
        payload.append(reinterpret_cast<const char*>(v->data()), v->size() * sizeof(double));
    return write_cache_file(path, kMagic, key, payload);
}

}  // namespace sparkle
