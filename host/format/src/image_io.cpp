// SPDX-License-Identifier: Apache-2.0
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfStringAttribute.h>
#include <png.h>
#include <unistd.h>

#include <stdexcept>

#include "exr_staging.hpp"
#include "sparkle/image.hpp"
#include "sparkle/version.hpp"

namespace sparkle {
namespace {

void check_image(const RgbImage& image) {
    if (image.width <= 0 || image.height <= 0 || image.rgb.size() != size_t(image.width) * image.height * 3)
        throw std::invalid_argument("write_images: the image's size does not match its pixels");
}

// The PNG's bytes by libpng's simplified API (8-bit sRGB RGB).
std::string encode_png(int width, int height, const std::vector<uint8_t>& display) {
    png_image image{};
    image.version = PNG_IMAGE_VERSION;
    image.width = png_uint_32(width);
    image.height = png_uint_32(height);
    image.format = PNG_FORMAT_RGB;
    png_alloc_size_t size = 0;
    if (!png_image_write_get_memory_size(image, size, 0, display.data(), 0, nullptr))
        throw std::runtime_error(std::string("cannot encode the PNG: ") + image.message);
    std::string bytes(size, '\0');
    if (!png_image_write_to_memory(&image, bytes.data(), &size, 0, display.data(), 0, nullptr))
        throw std::runtime_error(std::string("cannot encode the PNG: ") + image.message);
    bytes.resize(size);
    return bytes;
}

}  // namespace

void write_images(const std::string& exr_path, const RgbImage& linear, const std::string& png_path,
                  const std::vector<uint8_t>& display) {
    check_image(linear);
    const bool png = !png_path.empty();
    if (png && display.size() != linear.rgb.size())
        throw std::invalid_argument("write_images: the display image's size does not match the linear one's");
    Imf::Header header(linear.width, linear.height);
    header.compression() = Imf::ZIP_COMPRESSION;
    header.insert("software", Imf::StringAttribute(std::string("sparkle render ") + kVersion));
    Imf::FrameBuffer frame;
    const size_t xs = 3 * sizeof(float), ys = xs * size_t(linear.width);
    const char* names[3] = {"R", "G", "B"};
    for (int c = 0; c < 3; ++c) {
        header.channels().insert(names[c], Imf::Channel(Imf::FLOAT));
        frame.insert(names[c], Imf::Slice(Imf::FLOAT, (char*)(linear.rgb.data() + c), xs, ys));
    }
    // Both staged before either is renamed: a failure of the second leaves the first target too.
    std::string exr_temp = detail::stage_exr(exr_path, header, frame, linear.height), png_temp;
    try {
        if (png) png_temp = detail::stage_bytes(png_path, encode_png(linear.width, linear.height, display));
    } catch (...) {
        ::unlink(exr_temp.c_str());
        throw;
    }
    try {
        detail::commit_staged(exr_temp, exr_path, "an image");
    } catch (...) {
        if (png) ::unlink(png_temp.c_str());
        throw;
    }
    if (png) detail::commit_staged(png_temp, png_path, "an image");
}

RgbImage read_exr_image(const std::string& path) {
    Imf::InputFile file(path.c_str());
    const Imath::Box2i window = file.header().dataWindow();
    RgbImage image;
    image.width = window.max.x - window.min.x + 1;
    image.height = window.max.y - window.min.y + 1;
    image.rgb.assign(size_t(image.width) * image.height * 3, 0.0f);
    Imf::FrameBuffer frame;
    const size_t xs = 3 * sizeof(float), ys = xs * size_t(image.width);
    const char* names[3] = {"R", "G", "B"};
    char* base = (char*)image.rgb.data() - (window.min.x * xs + window.min.y * ys);
    for (int c = 0; c < 3; ++c) frame.insert(names[c], Imf::Slice(Imf::FLOAT, base + c * sizeof(float), xs, ys));
    file.setFrameBuffer(frame);
    file.readPixels(window.min.y, window.max.y);
    return image;
}

}  // namespace sparkle
