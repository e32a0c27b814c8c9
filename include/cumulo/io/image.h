/// @file image.h
/// @brief Float images in memory and multi-channel EXR output (Nuke's
///        channel names) through OpenEXR. Reading images, PNG previews and
///        gobo files go through OpenImageIO: cumulo/io/image_io.h.
#pragma once
#include "cumulo/io/exr_attributes.h"
#include "cumulo/uninitialized.h"

#include <cstdint>
#include <string>
#include <vector>

namespace cumulo::io {

/// A float image with named channels, stored channel-interleaved
/// (pixel-major: data[(y * width + x) * channels + c]), y = 0 the top row.
struct Image {
    int width = 0;
    int height = 0;
    std::vector<std::string> channels;  ///< e.g. R,G,B,A,key.R,key.G,key.B,Z
    std::vector<float, UninitializedAllocator<float>> data;

    Image() = default;
    /// All zero; with @a zero false, uninitialised: for a writer that sets
    /// every value (the renderer: an HD frame of 32 channels is 265 MB).
    Image(int w, int h, std::vector<std::string> names, bool zero = true);
    int channel_count() const { return int(channels.size()); }
    /// Index of a channel by name, or -1.
    int channel_index(const std::string& name) const;
    float& at(int x, int y, int c) { return data[(size_t(y) * width + x) * channels.size() + c]; }
    float at(int x, int y, int c) const { return data[(size_t(y) * width + x) * channels.size() + c]; }
};

/// How an EXR is written.
struct ExrOptions {
    bool half = true;  ///< colour channels as half; Z/ZBack always float
    std::string compression = "zip";
    /// zlib's level for zip and zips (1 fastest .. 9 smallest); 0:
    /// OpenEXR's default (4 in OpenEXR 3.1). An HD frame of 32 channels:
    /// level 1 writes in ~0.75× the time of 4, ~6 % larger (BENCHMARKS.md).
    int zip_level = 0;
    /// Extra string attributes for the header (e.g. "cumulo/settings").
    std::vector<std::pair<std::string, std::string>> attributes;
    /// Typed attributes for the header (exr_attributes.h; e.g. the camera's,
    /// render/camera_exr.h).
    std::vector<ExrAttribute> typed_attributes;
};

/// Writes @a image to @a path as OpenEXR with its channel names, atomically
/// (temporary name in the same folder, then rename).
/// Channels named Z or ZBack (or ending in .Z) are always 32-bit float.
/// @throw IoError unwritable folder or OpenEXR failure (message names the path);
///        InputError an attribute without a name, given twice, or one
///        OpenEXR sets itself (channels, dataWindow, ...)
void write_exr(const std::string& path, const Image& image, const ExrOptions& options = {});

/// A single-channel attenuation map for a gobo, values in [0, 1]:
/// the alpha channel when @a use_alpha and the image has one, else the
/// Rec.709 luminance (clamped to [0, 1]). data has width*height entries, y = 0 top.
/// Read from a file by io::read_gobo (image_io.h).
struct Gobo {
    int width = 0, height = 0;
    std::vector<float> data;
};

} // namespace cumulo::io
