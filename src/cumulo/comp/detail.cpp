/// @file detail.cpp
/// @brief Our images to and from OIIO's ImageBuf, checked ImageBufAlgo
///        calls (see detail.h).
#include "detail.h"
#include "../io/oiio_message.h"
#include "cumulo/error.h"

#include <OpenImageIO/deepdata.h>
#include <OpenImageIO/imagebufalgo.h>

#include <algorithm>
#include <cstring>

namespace cumulo::comp::detail {

using io::DeepImage;
using io::Image;
using io::detail::oiio_message;

std::string join(const std::vector<std::string>& v, const char* sep)
{
    std::string s;
    for (size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + v[i];
    return s;
}

int index_of(const std::vector<std::string>& names, const std::string& n)
{
    for (size_t i = 0; i < names.size(); ++i)
        if (names[i] == n) return int(i);
    return -1;
}

OIIO::ImageBuf checked(OIIO::ImageBuf buf, const char* what)
{
    if (buf.has_error()) throw Error(std::string(what) + " failed: " + oiio_message(buf.geterror()));
    return buf;
}

OIIO::ImageBuf renamed(const OIIO::ImageBuf& src, std::vector<int> order, std::vector<std::string> names,
                       std::vector<float> values)
{
    return checked(OIIO::ImageBufAlgo::channels(src, int(order.size()), order, values, names), "channels");
}

void check_layout(const Image& img, const char* what)
{
    const size_t want = size_t(std::max(img.width, 0)) * size_t(std::max(img.height, 0)) * img.channels.size();
    if (img.width < 0 || img.height < 0 || img.channels.empty() || img.data.size() != want)
        throw InputError(std::string(what) + ": an image of " + std::to_string(img.width) + "x" +
                         std::to_string(img.height) + " with " + std::to_string(img.channels.size()) +
                         " channels has " + std::to_string(img.data.size()) + " values");
}

OIIO::ImageBuf to_buf(const Image& img)
{
    OIIO::ImageSpec spec(img.width, img.height, img.channel_count(), OIIO::TypeDesc::FLOAT);
    spec.channelnames = img.channels;
    spec.alpha_channel = img.channel_index("A");
    OIIO::ImageBuf buf(spec, OIIO::InitializePixels::No);
    buf.set_pixels(buf.roi(), OIIO::TypeDesc::FLOAT, img.data.data());
    return buf;
}

Image to_image(const OIIO::ImageBuf& buf)
{
    const OIIO::ROI roi = buf.roi();
    Image img(roi.width(), roi.height(), buf.spec().channelnames);
    if (!buf.get_pixels(roi, OIIO::TypeDesc::FLOAT, img.data.data()))
        throw Error("could not read pixels back from OpenImageIO: " + oiio_message(buf.geterror()));
    return img;
}

OIIO::ImageBuf to_deep_buf(const DeepImage& d)
{
    const int nc = d.channel_count();
    OIIO::ImageSpec spec(d.width, d.height, nc, OIIO::TypeDesc::FLOAT);
    spec.channelnames = d.channels;
    spec.alpha_channel = 3;
    spec.z_channel = 4;
    spec.deep = true;
    OIIO::DeepData dd;
    std::vector<OIIO::TypeDesc> types(size_t(nc), OIIO::TypeDesc::FLOAT);
    dd.init(int64_t(d.width) * d.height, nc, types, d.channels);
    dd.set_all_samples(d.count);
    for (size_t p = 0; p < d.count.size(); ++p)
        if (d.count[p])
            std::memcpy(dd.data_ptr(int64_t(p), 0, 0), d.data.data() + size_t(d.offset[p]) * nc,
                        sizeof(float) * size_t(d.count[p]) * nc);
    OIIO::ImageBuf buf(spec, OIIO::InitializePixels::No);
    *buf.deepdata() = dd;
    return buf;
}

DeepImage from_deep_buf(const OIIO::ImageBuf& buf)
{
    const OIIO::ImageSpec& spec = buf.spec();
    const OIIO::DeepData& dd = *buf.deepdata();
    DeepImage d;
    d.width = spec.width;
    d.height = spec.height;
    d.channels = spec.channelnames;
    const int nc = d.channel_count();
    const size_t npix = size_t(d.width) * d.height;
    d.offset.resize(npix);
    d.count.resize(npix);
    std::uint64_t total = 0;
    for (size_t p = 0; p < npix; ++p) {
        d.offset[p] = std::uint32_t(total);
        d.count[p] = std::uint32_t(dd.samples(int64_t(p)));
        total += d.count[p];
    }
    if (total > 0xffffffffull) throw InputError("more than 4 billion deep samples");
    d.data.resize(size_t(total) * nc);
    for (size_t p = 0; p < npix; ++p)
        for (std::uint32_t s = 0; s < d.count[p]; ++s)
            for (int c = 0; c < nc; ++c)
                d.data[(size_t(d.offset[p]) + s) * nc + c] = dd.deep_value(int64_t(p), c, int(s));
    return d;
}

} // namespace cumulo::comp::detail
