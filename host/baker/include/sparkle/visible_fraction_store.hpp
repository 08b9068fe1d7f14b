// SPDX-License-Identifier: Apache-2.0
// A cache on disk of simulated visible-fraction tables (visible_fraction.hpp): the simulation
// depends on the paint alone and costs up to seconds, so a paint baked again (another grid, other
// levels, another light) reads its table back. It is only a cache: a file that is missing, short,
// corrupt, from another version or for another key is ignored (and replaced when the table is
// simulated again), and a directory that cannot be written only means that nothing is kept.
#pragma once
#include <string>

#include "sparkle/visible_fraction.hpp"

namespace sparkle {

// The bake's cache folder (cache_file.hpp's cache_dir).
std::string visible_fraction_cache_dir();

// The file of `key` in `dir`: dir/visible-fraction-<64-bit FNV-1a of the key, hex>.bin.
std::string visible_fraction_cache_path(const std::string& dir, const std::string& key);

// True when `path` holds a whole, checksummed table written for exactly `key`.
bool read_visible_fraction_table(const std::string& path, const std::string& key, VisibleFractionTable& table);

// Writes the table (not its replicates) next to `path` and renames it there, creating the
// directories on the way; false (and nothing left behind) where it cannot.
bool write_visible_fraction_table(const std::string& path, const std::string& key, const VisibleFractionTable& table);

}  // namespace sparkle
