// SPDX-License-Identifier: Apache-2.0
// Atomic file output shared by write_lut and export_engine_textures (internal to the format
// layer): a file is first written in full to a temporary beside its target (lut_temporary_path),
// synced to disk, and only then renamed over the target; a failure removes the temporary and
// leaves the target as it was.
#pragma once
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>

#include <atomic>
#include <functional>
#include <string>

namespace sparkle {
struct Lut;
namespace detail {

// The LUT header's sparkle* attributes (docs/lut-format.md §6): grid, axes, units, footprints,
// quantile levels, configuration, software and methods. Exported textures carry them too.
void insert_sparkle_attributes(Imf::Header& header, const Lut& lut);

// Throws std::runtime_error when `path` exists and is not a regular file (a FIFO, a device, a
// folder, a symbolic link: rename() would replace it, not write through it). `what` names the
// kind of file for the message ("a LUT").
void check_target(const std::string& path, const std::string& what = "a LUT");

// Writes the image `header` + `frame` (`height` scanlines from the data window's top) to a new
// temporary of `path`, synced to disk, and returns the temporary's path; `path` is not touched.
// Removes stale temporaries of `path` first. Cancellation (LutWriteCancelled) is checked every
// 256 rows; `progress` hears the share of rows written. On any error the temporary is removed.
std::string stage_exr(const std::string& path, const Imf::Header& header, const Imf::FrameBuffer& frame, int height,
                      const std::atomic<bool>* cancel = nullptr, const std::function<void(double)>& progress = {});

// The same for a file of `bytes` (a text file).
std::string stage_bytes(const std::string& path, const std::string& bytes);

// Renames a staged temporary over `path` (checking again that `path` is not something other than
// a regular file); on failure the temporary is removed and the error thrown.
void commit_staged(const std::string& temporary, const std::string& path, const std::string& what = "a LUT");

}  // namespace detail
}  // namespace sparkle
