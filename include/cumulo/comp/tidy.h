/// @file tidy.h
/// @brief The canonical form every deep operation takes its inputs to:
///        channels R, G, B, A, Z, ZBack first, samples tidy.
///
/// Deep images come from the renderer (already canonical: R, G, B, A, Z,
/// ZBack, then the light passes; samples sorted, not overlapping), from
/// files (comp/files.h; OIIO lists EXR channels sorted, other writers leave
/// samples unsorted or overlapping) or from arrays (Python's
/// make_deep_image). Every operation in comp/ makes its deep inputs
/// canonical first, so each of them accepts all three.
#pragma once
#include "cumulo/io/deep.h"

#include <cstddef>
#include <string>

namespace cumulo::comp {

/// @a image in canonical form: channels R, G, B, A, Z, ZBack first, then the
/// others in @a image's order. A missing ZBack is Z (point samples; a
/// channel spelled "zback" in another case counts as ZBack); missing R, G, B
/// are 0 (a matte: A and Z only). Samples are made tidy (sorted front to
/// back, not overlapping): overlaps of float rounding size (≤ 1e-5
/// relative, what a marcher's accumulated Z leaves between consecutive
/// samples) are closed by moving the earlier ZBack onto the later Z; real
/// overlaps are split and merged with OIIO's DeepData::split, sort and
/// merge_overlaps ("Interpreting OpenEXR Deep Pixels", Kainz 2013). An image
/// that is canonical already is returned as it is (no copy when moved in).
/// @param image the deep image (offsets and counts as io::DeepImage says)
/// @param untidy_pixels when given, set to how many pixels were not tidy
///        (and were made so)
/// @return the canonical image, same width and height
/// @throw InputError no A or no Z channel (the message lists the channels);
///        a sample whose Z is not finite or whose ZBack < Z ("pixel (x, y):
///        ..."); offsets or counts that do not match the samples
io::DeepImage tidy(io::DeepImage image, std::size_t* untidy_pixels = nullptr);

/// True when @a image is canonical: channels start R, G, B, A, Z, ZBack and
/// every pixel's samples are sorted front to back and do not overlap
/// (Z ≤ ZBack, each Z ≥ the previous ZBack, no two samples with equal Z and
/// ZBack). Deep outputs are checked with it before they are written with
/// deepImageState = TIDY.
bool is_tidy(const io::DeepImage& image);

/// Refuses two deep images that cannot be combined: different sizes ("@a
/// a_name and @a b_name have different resolutions: 4x3 and 5x3") or, with
/// @a same_channels, different sets of canonical channels ("... have
/// different channels: R,G,B,A,Z,ZBack and ..."). Channel order does not
/// matter: tidy() puts the common ones first.
/// @throw InputError as above; with @a same_channels, "<name>: deep image has
///        no A channel ..." for one without A or Z
void check_matching(const io::DeepImage& a, const std::string& a_name, const io::DeepImage& b,
                    const std::string& b_name, bool same_channels);

} // namespace cumulo::comp
