/// @file regrade.cpp
/// @brief Light passes regraded into a new beauty, optionally over a plate,
///        on ImageBufAlgo (see comp/regrade.h).
#include "cumulo/comp/regrade.h"
#include "cumulo/error.h"
#include "detail.h"

#include <OpenImageIO/imagebufalgo.h>

#include <cmath>
#include <set>

namespace cumulo::comp {

using detail::checked;
using detail::index_of;
using detail::join;
using detail::renamed;
using io::Image;

namespace {

/// The plate as a linear premultiplied RGBA float buffer of @a w x @a h.
OIIO::ImageBuf plate_rgba(const Image& plate, int w, int h)
{
    detail::check_layout(plate, "the plate");
    int r = plate.channel_index("R"), g = plate.channel_index("G"), b = plate.channel_index("B");
    if (r < 0 || g < 0 || b < 0) {
        int y = plate.channel_index("Y");
        if (y < 0) y = 0;
        r = g = b = y;
    }
    const int a = plate.channel_index("A");
    OIIO::ImageBuf rgba = renamed(detail::to_buf(plate), {r, g, b, a}, {"R", "G", "B", "A"}, {0, 0, 0, 1});
    if (plate.width != w || plate.height != h)
        rgba = checked(OIIO::ImageBufAlgo::resize(rgba, "", 0.0f, OIIO::ROI(0, w, 0, h, 0, 1, 0, 4)),
                       "resizing the plate");
    return rgba;
}

void check_grades(const std::vector<Grade>& grades, const std::vector<std::string>& passes, bool packed)
{
    std::set<std::string> seen;
    for (const Grade& g : grades) {
        if (index_of(passes, g.name) < 0) {
            std::string msg = "no light pass named '" + g.name + "' (";
            msg += packed ? "an RGB-packed image: its passes are R, G, B" : "passes: " + join(passes);
            throw InputError(msg + ")");
        }
        if (!seen.insert(g.name).second) throw InputError("pass '" + g.name + "' is graded twice");
        for (float v : {g.color[0], g.color[1], g.color[2], g.intensity})
            if (!std::isfinite(v) || v < 0)
                throw InputError("pass '" + g.name + "': colour and intensity must be finite and >= 0");
    }
}

} // namespace

std::vector<std::string> light_passes(const Image& image)
{
    const std::vector<std::string>& names = image.channels;
    std::vector<std::string> out;
    for (const std::string& n : names) {
        if (n.size() < 3 || n.compare(n.size() - 2, 2, ".R") != 0) continue;
        const std::string base = n.substr(0, n.size() - 2);
        if (index_of(names, base + ".G") >= 0 && index_of(names, base + ".B") >= 0 && index_of(out, base) < 0)
            out.push_back(base);
    }
    return out;
}

Image regrade(const Image& image, const std::vector<Grade>& grades, const Image* plate)
{
    detail::check_layout(image, "the image");
    const std::vector<std::string>& names = image.channels;
    std::vector<std::string> passes = light_passes(image);
    const bool packed = passes.empty();
    if (packed) {
        if (index_of(names, "R") < 0 || index_of(names, "G") < 0 || index_of(names, "B") < 0)
            throw InputError("no light passes (<name>.R/.G/.B) and no R, G, B to use as an RGB pack (channels: " +
                             join(names) + ")");
        passes = {"R", "G", "B"};
    }
    check_grades(grades, passes, packed);

    const OIIO::ImageBuf src = detail::to_buf(image);
    const OIIO::ROI roi = src.roi();
    OIIO::ImageBuf sum = OIIO::ImageBufAlgo::zero(OIIO::ROI(roi.xbegin, roi.xend, roi.ybegin, roi.yend, 0, 1, 0, 3));
    std::vector<OIIO::ImageBuf> layers;
    for (const std::string& pass : passes) {
        float k[3] = {1.0f, 1.0f, 1.0f};
        for (const Grade& g : grades)
            if (g.name == pass)
                for (int c = 0; c < 3; ++c) k[c] = g.color[size_t(c)] * g.intensity;
        std::vector<int> order = packed ? std::vector<int>(3, index_of(names, pass))
                                        : std::vector<int>{index_of(names, pass + ".R"), index_of(names, pass + ".G"),
                                                           index_of(names, pass + ".B")};
        OIIO::ImageBuf rgb = renamed(src, order, {"R", "G", "B"});
        rgb = checked(OIIO::ImageBufAlgo::mul(rgb, OIIO::cspan<float>(k, 3)), "mul");
        sum = checked(OIIO::ImageBufAlgo::add(sum, rgb), "add");
        if (!packed) layers.push_back(renamed(rgb, {0, 1, 2}, {pass + ".R", pass + ".G", pass + ".B"}));
    }
    // Alpha is the render's: regrading light does not change coverage.
    const int a = index_of(names, "A");
    OIIO::ImageBuf alpha = a >= 0 ? renamed(src, {a}, {"A"}) : renamed(sum, {-1}, {"A"}, {1.0f});
    OIIO::ImageBuf out = checked(OIIO::ImageBufAlgo::channel_append(sum, alpha), "channel_append");
    out.specmod().alpha_channel = 3;
    if (plate) out = checked(OIIO::ImageBufAlgo::over(out, plate_rgba(*plate, roi.width(), roi.height())), "over");
    for (const OIIO::ImageBuf& layer : layers)
        out = checked(OIIO::ImageBufAlgo::channel_append(out, layer), "channel_append");
    const int z = index_of(names, "Z");
    if (z >= 0) out = checked(OIIO::ImageBufAlgo::channel_append(out, renamed(src, {z}, {"Z"})), "channel_append");
    return detail::to_image(out);
}

} // namespace cumulo::comp
