/// @file open_image.h
/// @brief Private: how image_io.cpp and src/cumulo/comp/ open an image file
///        with OpenImageIO, after check_image_file, in one of the formats
///        cumulo reads, and only as what its name says it is.
#pragma once
#include <OpenImageIO/imageio.h>

#include <memory>
#include <string>

namespace cumulo::io::detail {

/// Opens @a path for reading (with @a config, OIIO's open hints, if given).
/// OIIO alone would try every reader it has on a file its named reader
/// refuses: a 122-byte file named .exr decoded as WebP, a 16384-pixel square
/// allocated in WebP's open (fuzz_gobo_exr). Here the file's contents must be
/// OpenEXR, Radiance HDR, PNG, TIFF or JPEG, and the format its extension
/// names, if it names one.
/// @throw IoError (naming the file) missing, a directory, refused by
///        check_image_file, another format, or unreadable
std::unique_ptr<OIIO::ImageInput> open_image(const std::string& path, const OIIO::ImageSpec* config = nullptr);

/// Reads the open image's pixels (subimage 0, every channel) as float into
/// @a out (width × height × nchannels, interleaved): in the file's own
/// layout first, then converted per channel, so that OIIO allocates no
/// conversion buffer of its own; the caller's memory estimate counts that
/// native copy (spec.pixel_bytes(true) a pixel).
/// @return false where OIIO's read fails (in.geterror() says why)
bool read_as_float(OIIO::ImageInput& in, float* out);

} // namespace cumulo::io::detail
