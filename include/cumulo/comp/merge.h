/// @file merge.h
/// @brief Merging deep images: chunks rendered apart combined into one.
#pragma once
#include "cumulo/io/deep.h"

#include <vector>

namespace cumulo::comp {

/// Merges deep images (ImageBufAlgo::deep_merge, pairwise, in order): the
/// samples of all inputs are split against each other where they overlap
/// and combined (Kainz 2013), so chunks of a cloud rendered apart merge to
/// the render of the whole (where neither shadows the other).
/// @param inputs two or more deep images of one size and one set of
///        channels, canonical or not (see tidy())
/// @param occlusion_cull drop samples behind a sample of alpha ≥ 1 (OIIO
///        tests each sample's own alpha, not the accumulated one)
/// @return a canonical (tidy) float deep image, channels in the first
///         input's canonical order
/// @throw InputError fewer than two inputs; inputs of different sizes or
///        channel sets ("input 1 and input 2 have different channels: ...");
///        what tidy() throws for an input ("input 2: ...")
io::DeepImage deep_merge(const std::vector<io::DeepImage>& inputs, bool occlusion_cull = false);

/// deep_merge() of images held elsewhere (none null), without copying them:
/// what the Python binding and the file layer call.
io::DeepImage deep_merge(const std::vector<const io::DeepImage*>& inputs, bool occlusion_cull = false);

} // namespace cumulo::comp
