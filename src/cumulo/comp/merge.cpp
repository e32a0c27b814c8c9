/// @file merge.cpp
/// @brief Deep merge on ImageBufAlgo::deep_merge (see comp/merge.h).
#include "cumulo/comp/merge.h"
#include "cumulo/comp/tidy.h"
#include "cumulo/error.h"
#include "detail.h"

#include <OpenImageIO/imagebufalgo.h>

namespace cumulo::comp {

using io::DeepImage;

DeepImage deep_merge(const std::vector<DeepImage>& inputs, bool occlusion_cull)
{
    std::vector<const DeepImage*> p;
    for (const DeepImage& d : inputs) p.push_back(&d);
    return deep_merge(p, occlusion_cull);
}

DeepImage deep_merge(const std::vector<const DeepImage*>& inputs, bool occlusion_cull)
{
    if (inputs.size() < 2)
        throw InputError("deep merge needs at least two inputs, got " + std::to_string(inputs.size()));
    const auto name = [](size_t i) { return "input " + std::to_string(i + 1); };
    for (size_t i = 0; i < inputs.size(); ++i)
        if (!inputs[i]) throw InputError(name(i) + ": no image (null)");
    for (size_t i = 1; i < inputs.size(); ++i) check_matching(*inputs[0], name(0), *inputs[i], name(i), true);
    const std::vector<std::string> order = detail::canonical_channels(inputs[0]->channels);
    // Every input in the first one's channel order, float, tidy.
    OIIO::ImageBuf acc;
    for (size_t i = 0; i < inputs.size(); ++i) {
        DeepImage storage;
        OIIO::ImageBuf next;
        try {
            next = detail::to_deep_buf(detail::canonical_in(*inputs[i], order, storage));
        } catch (const InputError& e) {
            throw InputError(name(i) + ": " + e.what());
        }
        acc = i == 0 ? std::move(next)
                     : detail::checked(OIIO::ImageBufAlgo::deep_merge(acc, next, occlusion_cull), "deep_merge");
    }
    // OIIO splits and sorts where both inputs have samples, but leaves what
    // it cannot fix (coincident samples, rounding overlaps): tidy again.
    return detail::tidy_as(detail::from_deep_buf(acc), order, nullptr);
}

} // namespace cumulo::comp
