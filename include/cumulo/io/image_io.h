/// @file image_io.h
/// @brief Image files through OpenImageIO: PNG previews, reading any image
///        as float, gobos. Its own library (cumulo_imageio) and Python module
///        (cumulo._imageio), so the core never loads OIIO.
#pragma once
#include "cumulo/io/color.h"
#include "cumulo/io/image.h"

#include <string>

namespace cumulo::io {

/// Writes an 8-bit PNG preview, atomically: the image's R,G,B,A
/// (premultiplied, in @a preview's working space) composited over
/// @a background (same space), then through the OpenColorIO display and view
/// of @a preview (default: sRGB, un-tone-mapped). Missing A means opaque.
/// @throw IoError unwritable folder or OIIO failure (message names the path);
///        InputError if R, G or B is missing, or for an unknown display/view
void write_png(const std::string& path, const Image& image, const float background[3], const Preview& preview);

/// Checks an image file's structure before OpenImageIO opens it (every
/// reader here calls it, and so does comp's; other formats pass untouched),
/// where the libraries underneath trust the file too far (found by the fuzz
/// targets; fuzz/regressions/):
/// - EXR: the header's sizes (check_exr_structure), then its channels with
///   OpenEXR: OIIO 2.4 aborts the process (an assertion release builds
///   keep) on a channel of an unknown pixel type, which OpenEXR reads
///   without complaint; and a deep data window larger than the file could
///   hold the sample counts of.
/// - PNG: each chunk's length against the bytes left (Debian's libpng
///   allocates what a chunk claims).
/// @throw IoError naming the file and what does not fit; an EXR OpenEXR
///        cannot read
void check_image_file(const std::string& path);

/// Reads an image (OpenEXR, Radiance HDR, PNG, TIFF or JPEG, and the format
/// its extension names: detail::open_image) as float,
/// channels named as in the file (OIIO's names: R,G,B,A or Y...), values as
/// stored (8-bit files / 255), colour premultiplied by alpha.
/// @throw IoError missing, unreadable or truncated file
Image read_image(const std::string& path);

/// read_image() with its colours converted to @a colors' working space from
/// the file's space (ColorIn says how that is found). Grey files (one colour
/// channel) stay grey: the working space's luminance of the converted grey.
/// @throw IoError as read_image; InputError an unknown file_space (naming the path)
Image read_image(const std::string& path, const ColorIn& colors);

/// The attribute @a name of an image file's header as text (OIIO's
/// formatting: a string as it is, numbers and arrays comma-separated; ""
/// when the header has no such attribute).
/// @throw IoError missing or unreadable file
std::string read_attribute(const std::string& path, const std::string& name);

/// The gobo of an image file (see io::Gobo): alpha when @a use_alpha and
/// the file has it, else the luminance of its colours in the working space.
/// @throw IoError as read_image
Gobo read_gobo(const std::string& path, bool use_alpha, const ColorIn& colors);

} // namespace cumulo::io
