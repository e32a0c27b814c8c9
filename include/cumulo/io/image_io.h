/// @file image_io.h
/// @brief Image files through OpenImageIO: PNG previews, reading any image
///        as float, gobos. Its own library (cumulo_imageio) and Python module
///        (cumulo._imageio), so the core never loads OIIO.
#pragma once
#include "cumulo/io/image.h"

#include <string>

namespace cumulo::io {

/// Writes an 8-bit sRGB PNG preview, atomically: the image's R,G,B,A
/// (premultiplied) composited over @a background (linear RGB), then encoded
/// with the sRGB transfer curve. Missing A means opaque.
/// @throw IoError unwritable folder or OIIO failure (message names the path); InputError if R, G or B is missing
void write_png(const std::string& path, const Image& image, const float background[3]);

/// Reads an image (PNG, EXR, TIFF, JPEG... anything OIIO reads) as float,
/// channels named as in the file (OIIO's names: R,G,B,A or Y...). 8-bit files
/// are linearized from sRGB when @a linearize_srgb is true.
/// @throw IoError missing, unreadable or truncated file
Image read_image(const std::string& path, bool linearize_srgb = true);

/// The gobo of an image file (see io::Gobo): alpha when @a use_alpha and
/// the file has it, else luminance. @throw IoError as read_image
Gobo read_gobo(const std::string& path, bool use_alpha);

} // namespace cumulo::io
