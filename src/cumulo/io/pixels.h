/// @file pixels.h
/// @brief Private pixel helpers shared by the EXR writer (image.cpp, OpenEXR)
///        and the OpenImageIO files (image_io.cpp): the sRGB curve, channel
///        roles by name, and the checks every written image passes.
#pragma once
#include "cumulo/io/image.h"

#include <cmath>
#include <string>

namespace cumulo::io::detail {

// ---- the sRGB transfer curve (IEC 61966-2-1) --------------------------------

inline float srgb_encode(float linear)
{
    if (!(linear > 0.0f)) return 0.0f;  // also NaN
    if (linear >= 1.0f) return 1.0f;
    return linear <= 0.0031308f ? 12.92f * linear : 1.055f * std::pow(linear, 1.0f / 2.4f) - 0.055f;
}

inline float srgb_decode(float encoded)
{
    if (encoded <= 0.04045f) return encoded / 12.92f;
    return std::pow((encoded + 0.055f) / 1.055f, 2.4f);
}

inline bool is_depth_channel(const std::string& name)
{
    if (name == "Z" || name == "ZBack") return true;
    return name.size() >= 2 && name.compare(name.size() - 2, 2, ".Z") == 0;
}

inline bool is_alpha_name(const std::string& name)
{
    if (name == "A" || name == "a" || name == "Alpha" || name == "alpha") return true;
    return name.size() >= 2 && name.compare(name.size() - 2, 2, ".A") == 0;
}

/// An image that can be written to @a path: a size, channels, and as many
/// values as they say. @throw InputError naming @a path
void check_image(const std::string& path, const Image& image);

} // namespace cumulo::io::detail
