// SPDX-License-Identifier: Apache-2.0
// Bulk float buffers (a LUT, an image) backed by transparent huge pages where the kernel offers
// them.
#include <sys/mman.h>

#include <cstdlib>
#include <new>

#include "sparkle/lut.hpp"

namespace sparkle {

namespace {
constexpr std::size_t kHugePage = std::size_t(2) << 20;
// Below this, rounding up to whole huge pages wastes more than it saves.
constexpr std::size_t kHugeFrom = 4 * kHugePage;
}  // namespace

void* allocate_bulk(std::size_t bytes) {
    if (bytes < kHugeFrom) return ::operator new(bytes);
    if (bytes > std::size_t(-1) - kHugePage) throw std::bad_alloc();
    const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
    void* p = std::aligned_alloc(kHugePage, rounded);
    if (!p) throw std::bad_alloc();
    // Advice only: where THP is off (or not "madvise"/"always") this fails or does nothing and the
    // buffer is ordinary 4 kiB pages.
    (void)madvise(p, rounded, MADV_HUGEPAGE);
    return p;
}

void free_bulk(void* p, std::size_t bytes) noexcept {
    if (bytes < kHugeFrom) ::operator delete(p);
    else std::free(p);  // NOLINT(cppcoreguidelines-no-malloc): it came from aligned_alloc
}

}  // namespace sparkle
