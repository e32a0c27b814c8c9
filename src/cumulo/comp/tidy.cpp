/// @file tidy.cpp
/// @brief Deep images to canonical form: channel order, sorted and
///        non-overlapping samples (see comp/tidy.h).
#include "cumulo/comp/tidy.h"
#include "cumulo/error.h"
#include "detail.h"

#include <OpenImageIO/deepdata.h>
#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <set>

namespace cumulo::comp {

using detail::index_of;
using detail::join;
using io::DeepImage;
namespace OIIO = OIIO_NAMESPACE;

namespace {

const char* const kDeepFirst[6] = {"R", "G", "B", "A", "Z", "ZBack"};

/// Source channel of each canonical channel (-1: R, G, B missing → 0).
std::vector<int> channel_map(const std::vector<std::string>& src, const std::vector<std::string>& canonical)
{
    std::vector<int> map;
    for (const std::string& n : canonical) {
        int i = index_of(src, n);
        if (i < 0 && n == "ZBack") {
            for (size_t k = 0; k < src.size(); ++k)
                if (OIIO::Strutil::iequals(src[k], "ZBack")) i = int(k);
            if (i < 0) i = index_of(src, "Z");  // no ZBack: point samples
        }
        map.push_back(i);
    }
    return map;
}

/// Offsets and counts that address the samples, or InputError.
void check_deep_layout(const DeepImage& d)
{
    if (d.width < 0 || d.height < 0)
        throw InputError("deep image of negative size " + std::to_string(d.width) + "x" + std::to_string(d.height));
    const size_t npix = size_t(d.width) * size_t(d.height);
    if (d.count.size() != npix || d.offset.size() != npix)
        throw InputError("deep image of " + std::to_string(d.width) + "x" + std::to_string(d.height) + " has " +
                         std::to_string(d.count.size()) + " counts and " + std::to_string(d.offset.size()) +
                         " offsets");
    const size_t nc = d.channels.size();
    if (nc == 0 ? !d.data.empty() : d.data.size() % nc != 0)
        throw InputError("deep image data of " + std::to_string(d.data.size()) + " values is not whole samples of " +
                         std::to_string(nc) + " channels");
    const std::uint64_t n = d.sample_count();
    for (size_t p = 0; p < npix; ++p)
        if (std::uint64_t(d.offset[p]) + d.count[p] > n)
            throw InputError("deep image pixel " + std::to_string(p) + " addresses samples past the last one (" +
                             std::to_string(n) + ")");
}

/// A one-pixel OIIO DeepData holding @a px (n samples of nc floats) for
/// DeepData's split / sort / merge_overlaps; back into @a px afterwards.
struct PixelDeep {
    OIIO::DeepData dd;
    int nc;
    PixelDeep(const std::vector<std::string>& names, const std::vector<float>& px, int n) : nc(int(names.size()))
    {
        std::vector<OIIO::TypeDesc> types(size_t(nc), OIIO::TypeDesc::FLOAT);
        dd.init(1, nc, types, names);
        dd.set_samples(0, n);
        if (n) std::memcpy(dd.data_ptr(0, 0, 0), px.data(), sizeof(float) * size_t(n) * nc);
    }
    int back(std::vector<float>& px) const
    {
        const int n = dd.samples(0);
        px.resize(size_t(n) * nc);
        if (n) std::memcpy(px.data(), dd.data_ptr(0, 0, 0), sizeof(float) * size_t(n) * nc);
        return n;
    }
};

enum class Order { Tidy, Unsorted, Overlapping };

/// How @a n samples of @a nc channels (Z at 4, ZBack at 5) are ordered.
Order order_of(const float* px, int n, int nc)
{
    Order o = Order::Tidy;
    for (int s = 1; s < n; ++s) {
        const float z0 = px[size_t(s - 1) * nc + 4], b0 = px[size_t(s - 1) * nc + 5];
        const float z1 = px[size_t(s) * nc + 4], b1 = px[size_t(s) * nc + 5];
        if (z1 < z0 || (z1 == z0 && b1 < b0)) return Order::Unsorted;
        if (z1 < b0 || (z1 == z0 && b1 == b0)) o = Order::Overlapping;
    }
    return o;
}

std::string pixel_name(const DeepImage& d, size_t p)
{
    return "pixel (" + std::to_string(p % size_t(d.width)) + ", " + std::to_string(p / size_t(d.width)) + ")";
}

/// InputError for a sample whose depths make no sense.
void check_depths(const float* px, int n, int nc, const DeepImage& d, size_t p)
{
    for (int s = 0; s < n; ++s) {
        const float z = px[size_t(s) * nc + 4], b = px[size_t(s) * nc + 5];
        if (!std::isfinite(z) || std::isnan(b))
            throw InputError(pixel_name(d, p) + ": a sample has a depth that is not a number (Z " + std::to_string(z) +
                             ")");
        if (b < z)
            throw InputError(pixel_name(d, p) + ": a sample has ZBack " + std::to_string(b) + " < Z " +
                             std::to_string(z));
    }
}

/// Makes one pixel's samples (depths checked) tidy; returns the new count.
int tidy_pixel(std::vector<float>& px, int n, const std::vector<std::string>& names, const std::string& where)
{
    const int nc = int(names.size());
    if (order_of(px.data(), n, nc) == Order::Unsorted) {
        PixelDeep d(names, px, n);
        d.dd.sort(0);
        n = d.back(px);
    }
    // A sample's ZBack a rounding error past the next sample's Z (marchers
    // accumulate the two separately): close the gap rather than split off a
    // sliver sample.
    for (int s = 1; s < n; ++s) {
        float& b0 = px[size_t(s - 1) * nc + 5];
        const float z0 = px[size_t(s - 1) * nc + 4], z1 = px[size_t(s) * nc + 4];
        if (z1 < b0 && z1 > z0 && b0 - z1 <= 1e-5f * std::max(1.0f, std::abs(z1))) b0 = z1;
    }
    if (order_of(px.data(), n, nc) != Order::Tidy) {
        // Real overlaps: split every sample at every other's Z and ZBack,
        // then combine the coincident pieces (what DeepData::merge_deep_pixels
        // does for two images, here within one).
        PixelDeep d(names, px, n);
        for (int s = 0; s < d.dd.samples(0); ++s) {
            const float z = d.dd.deep_value(0, 4, s), b = d.dd.deep_value(0, 5, s);
            d.dd.split(0, z);
            d.dd.split(0, b);
        }
        d.dd.sort(0);
        d.dd.merge_overlaps(0);
        n = d.back(px);
    }
    if (order_of(px.data(), n, nc) != Order::Tidy)
        throw Error(where + ": could not sort the deep samples into non-overlapping order");
    return n;
}

} // namespace

namespace detail {

std::vector<std::string> canonical_channels(const std::vector<std::string>& names)
{
    if (index_of(names, "A") < 0) throw InputError("deep image has no A channel (channels: " + join(names) + ")");
    if (index_of(names, "Z") < 0) throw InputError("deep image has no Z channel (channels: " + join(names) + ")");
    std::vector<std::string> out(kDeepFirst, kDeepFirst + 6);
    for (const std::string& n : names)
        if (index_of(out, n) < 0 && !OIIO::Strutil::iequals(n, "ZBack")) out.push_back(n);
    return out;
}

bool is_canonical(const DeepImage& in, const std::vector<std::string>& order)
{
    check_deep_layout(in);
    if (in.channels != order) return false;
    const int nc = int(order.size());
    for (size_t p = 0; p < in.count.size(); ++p) {
        const float* px = in.data.data() + size_t(in.offset[p]) * nc;
        check_depths(px, int(in.count[p]), nc, in, p);
        if (order_of(px, int(in.count[p]), nc) != Order::Tidy) return false;
    }
    return true;
}

const DeepImage& canonical_in(const DeepImage& image, const std::vector<std::string>& order, DeepImage& storage)
{
    if (is_canonical(image, order)) return image;
    storage = tidy_as(image, order, nullptr);
    return storage;
}

DeepImage tidy_as(DeepImage in, const std::vector<std::string>& order, size_t* untidy_pixels)
{
    if (untidy_pixels) *untidy_pixels = 0;
    // Canonical already (the renderer's output, a file written tidy): as it is.
    if (is_canonical(in, order)) return in;
    const int nc = int(order.size());
    const size_t npix = in.count.size();
    const std::vector<int> map = channel_map(in.channels, order);
    const size_t snc = in.channels.size();
    DeepImage out;
    out.width = in.width;
    out.height = in.height;
    out.channels = order;
    out.offset.assign(npix, 0);
    out.count.assign(npix, 0);
    out.data.reserve(size_t(in.sample_count()) * size_t(nc));
    std::vector<float> px;
    for (size_t p = 0; p < npix; ++p) {
        out.offset[p] = std::uint32_t(out.sample_count());
        int n = int(in.count[p]);
        if (!n) continue;
        const float* src = in.data.data() + size_t(in.offset[p]) * snc;
        px.resize(size_t(n) * nc);
        for (int s = 0; s < n; ++s)
            for (int c = 0; c < nc; ++c) px[size_t(s) * nc + c] = map[c] < 0 ? 0.0f : src[size_t(s) * snc + map[c]];
        check_depths(px.data(), n, nc, in, p);
        if (order_of(px.data(), n, nc) != Order::Tidy) {
            if (untidy_pixels) ++*untidy_pixels;
            n = tidy_pixel(px, n, order, pixel_name(in, p));
        }
        if (out.sample_count() + size_t(n) > 0xffffffffull) throw InputError("more than 4 billion deep samples");
        out.count[p] = std::uint32_t(n);
        out.data.insert(out.data.end(), px.begin(), px.begin() + size_t(n) * nc);
    }
    return out;
}

} // namespace detail

DeepImage tidy(DeepImage image, size_t* untidy_pixels)
{
    const std::vector<std::string> order = detail::canonical_channels(image.channels);
    return detail::tidy_as(std::move(image), order, untidy_pixels);
}

bool is_tidy(const DeepImage& img)
{
    const int nc = img.channel_count();
    if (nc < 6) return false;
    for (int i = 0; i < 6; ++i)
        if (img.channels[size_t(i)] != kDeepFirst[i]) return false;
    for (size_t p = 0; p < img.count.size(); ++p) {
        const float* px = img.data.data() + size_t(img.offset[p]) * nc;
        for (std::uint32_t s = 0; s < img.count[p]; ++s) {
            const float z = px[size_t(s) * nc + 4], b = px[size_t(s) * nc + 5];
            if (!(z <= b)) return false;
            if (s > 0) {
                const float z0 = px[size_t(s - 1) * nc + 4], b0 = px[size_t(s - 1) * nc + 5];
                if (z < b0 || (z == z0 && b == b0)) return false;
            }
        }
    }
    return true;
}

void check_matching(const DeepImage& a, const std::string& a_name, const DeepImage& b, const std::string& b_name,
                    bool same_channels)
{
    if (a.width != b.width || a.height != b.height)
        throw InputError(a_name + " and " + b_name + " have different resolutions: " + std::to_string(a.width) + "x" +
                         std::to_string(a.height) + " and " + std::to_string(b.width) + "x" + std::to_string(b.height));
    if (!same_channels) return;
    const auto channels_of = [](const DeepImage& d, const std::string& name) {
        try {
            return detail::canonical_channels(d.channels);
        } catch (const InputError& e) {
            throw InputError(name + ": " + e.what());
        }
    };
    const std::vector<std::string> ca = channels_of(a, a_name), cb = channels_of(b, b_name);
    if (std::set<std::string>(ca.begin(), ca.end()) != std::set<std::string>(cb.begin(), cb.end()))
        throw InputError(a_name + " and " + b_name + " have different channels: " + join(ca, ",") + " and " +
                         join(cb, ","));
}

} // namespace cumulo::comp
