/// @file exr_attributes.h
/// @brief Typed OpenEXR header attributes (besides the string ones of
///        ExrOptions::attributes): what a file says about how it was made,
///        e.g. the camera (render/camera_exr.h: worldToCamera, worldToNDC,
///        the lens), written by io::write_exr and io::write_deep_exr, read
///        back by read_exr_attributes, and carried from a compositing
///        operation's input to its output by carried_attributes.
///
/// A value is one of the alternatives of ExrValue, each written as the
/// OpenEXR attribute type of the same name (string, int, float, v2f, v3f,
/// m44f, chromaticities). Matrices are Imath's: row-major and for row vectors, p' = p · M
/// (the translation in the last row). Another type is one alternative more here and one case more in each of the writer
/// (insert) and the reader (value_of) of src/cumulo/io/exr_attributes.cpp;
/// the Python binding converts any alternative nanobind's STL casters know.
#pragma once
#include <array>
#include <string>
#include <variant>
#include <vector>

namespace cumulo::io {

using V2f = std::array<float, 2>;
using V3f = std::array<float, 3>;
/// m[row][column], row vectors (Imath::M44f's layout).
using M44f = std::array<std::array<float, 4>, 4>;
/// CIE 1931 xy of a space's red, green and blue primaries and white point,
/// in OpenEXR's `chromaticities` order: red x, y, green x, y, blue x, y,
/// white x, y (written as the chromaticities type; io/color.h).
using Chromaticities = std::array<float, 8>;

/// The value of a typed attribute (the OpenEXR types string, int, float,
/// v2f, v3f, m44f, chromaticities).
using ExrValue = std::variant<std::string, int, float, V2f, V3f, M44f, Chromaticities>;

/// One header attribute.
struct ExrAttribute {
    std::string name;
    ExrValue value;
};

/// Walks the header(s) of the OpenEXR file @a path as the file layout
/// defines them (magic, version; per part, attributes `name\0 type\0
/// int32 size, size bytes`, ended by an empty name; a multi-part file's
/// headers one after another, ended by an empty header) and checks every
/// size field against the bytes left in the file before anything reads it:
/// OpenEXR 3.1 allocates what an attribute claims, 2 GiB for a 2 KB file
/// (found by fuzz_deep_exr). The walk reads each value as OpenEXR does (a
/// channel list up to its empty name, a fixed-size type for its own size)
/// and refuses a size field that disagrees, so both stop at the same bytes.
/// Called before every OpenEXR or OpenImageIO read
/// of an EXR. A file that is not OpenEXR passes.
/// @throw IoError (a truncated or corrupt file) naming the file, the
///        attribute and the byte offset
void check_exr_structure(const std::string& path);

/// The attributes of the header of the OpenEXR file @a path (its first
/// part; flat or deep) whose types ExrValue holds, in the header's (name)
/// order. The attributes OpenEXR itself sets (channels, compression,
/// dataWindow, displayWindow, lineOrder, pixelAspectRatio,
/// screenWindowCenter, screenWindowWidth, tiles, name, type, version,
/// chunkCount, maxSamplesPerPixel) are left out. A file that is not OpenEXR (a PNG plate)
/// has none: an empty list.
/// @throw IoError a missing file, or an OpenEXR file whose header cannot
///        be read (the message names the path)
[[nodiscard]] std::vector<ExrAttribute> read_exr_attributes(const std::string& path);

/// Of @a attributes, those an image made from the image they describe
/// pixel for pixel (a flatten, a merge, a holdout, a regrade, a depth map)
/// still has, so compositing carries them from its input to its output:
/// the camera (worldToCamera, worldToNDC and every cumulo/camera/ one) and
/// the colour space (chromaticities, cumulo/working_space).
[[nodiscard]] std::vector<ExrAttribute> carried_attributes(const std::vector<ExrAttribute>& attributes);

} // namespace cumulo::io
