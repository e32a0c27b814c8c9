/// @file compositing.cpp
/// @brief Pass regrading, deep flatten / merge / holdout and depth maps on
///        OpenImageIO (see compositing.h for the conventions).
///
/// Files are read with ImageInput, not ImageBuf(name): an ImageBuf made from
/// a file name goes through OIIO's shared ImageCache, which would hand a
/// long-lived process (Python) the old pixels of a file rewritten since.
#include "cumulo/io/compositing.h"
#include "cumulo/io/image_io.h"
#include "cumulo/error.h"
#include "oiio_message.h"

#include <OpenImageIO/deepdata.h>
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>
#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <set>

namespace fs = std::filesystem;
namespace OIIO = OIIO_NAMESPACE;

namespace cumulo::io {

using detail::oiio_message;

namespace {

const char* const kDeepFirst[6] = {"R", "G", "B", "A", "Z", "ZBack"};

std::string join(const std::vector<std::string>& v, const char* sep = ", ")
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

/// ImageBufAlgo results carry their error in the buffer.
OIIO::ImageBuf checked(OIIO::ImageBuf buf, const std::string& path, const char* what)
{
    if (buf.has_error())
        throw IoError(file_message(path, std::string(what) + " failed: " + oiio_message(buf.geterror())));
    return buf;
}

std::string size_text(const OIIO::ImageSpec& s)
{
    std::string t = std::to_string(s.full_width) + "x" + std::to_string(s.full_height);
    if (s.full_x || s.full_y) t += " at (" + std::to_string(s.full_x) + ", " + std::to_string(s.full_y) + ")";
    return t;
}

bool same_display(const OIIO::ImageSpec& a, const OIIO::ImageSpec& b)
{
    return a.full_x == b.full_x && a.full_y == b.full_y && a.full_width == b.full_width &&
        a.full_height == b.full_height;
}

/// An open file: its spec, and the deep samples or flat pixels.
struct Loaded {
    std::string path;
    OIIO::ImageSpec spec;
    bool deep = false;
    OIIO::DeepData deepdata;      ///< deep: over the data window
    OIIO::ImageBuf flat;          ///< flat: float, over the data window
};

Loaded load(const std::string& path)
{
    std::error_code ec;
    if (!fs::exists(path, ec)) throw IoError(file_message(path, "no such file"));
    if (fs::is_directory(path, ec)) throw IoError(file_message(path, "is a directory, not an image"));
    auto in = OIIO::ImageInput::open(path);
    if (!in) throw IoError(file_message(path, "cannot read image: " + oiio_message(OIIO::geterror())));
    Loaded L;
    L.path = path;
    L.spec = in->spec();
    L.deep = L.spec.deep;
    if (L.spec.width <= 0 || L.spec.height <= 0 || L.spec.nchannels <= 0) {
        in->close();
        throw IoError(file_message(path, "image has no pixels"));
    }
    if (L.spec.depth > 1) {
        in->close();
        throw IoError(file_message(path, "volume images are not supported"));
    }
    bool ok;
    if (L.deep) {
        ok = in->read_native_deep_image(0, 0, L.deepdata);
    } else {
        OIIO::ImageSpec fs = L.spec;
        fs.set_format(OIIO::TypeDesc::FLOAT);
        fs.channelformats.clear();
        L.flat.reset(fs, OIIO::InitializePixels::No);
        ok = in->read_image(0, 0, 0, L.spec.nchannels, OIIO::TypeDesc::FLOAT, L.flat.localpixels());
    }
    if (!ok) {
        const std::string msg = oiio_message(in->geterror());
        in->close();
        throw IoError(
            file_message(path, std::string("unreadable or truncated ") + (L.deep ? "deep " : "") + "image: " + msg));
    }
    in->close();
    return L;
}

// ---- deep: canonical channels, tidy samples ------------------------------------

/// Channel names of a deep file in the canonical order (R, G, B, A, Z, ZBack,
/// then the others in file order), or InputError without A or Z.
std::vector<std::string> canonical_names(const Loaded& L)
{
    const auto& names = L.spec.channelnames;
    if (index_of(names, "A") < 0)
        throw InputError(file_message(L.path, "deep image has no A channel (channels: " + join(names) + ")"));
    if (index_of(names, "Z") < 0)
        throw InputError(file_message(L.path, "deep image has no Z channel (channels: " + join(names) + ")"));
    std::vector<std::string> out(kDeepFirst, kDeepFirst + 6);
    for (const std::string& n : names)
        if (index_of(out, n) < 0 && !OIIO::Strutil::iequals(n, "ZBack")) out.push_back(n);
    return out;
}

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

Order order_of(const std::vector<float>& px, int n, int nc)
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

/// Makes one pixel's samples tidy; returns the new count.
/// @a where names the pixel for an error about bad samples.
int tidy_pixel(std::vector<float>& px, int n, const std::vector<std::string>& names, const std::string& where,
               size_t* fixed)
{
    const int nc = int(names.size());
    for (int s = 0; s < n; ++s) {
        const float z = px[size_t(s) * nc + 4], b = px[size_t(s) * nc + 5];
        if (!std::isfinite(z) || std::isnan(b))
            throw InputError(where + ": a sample has a depth that is not a number (Z " + std::to_string(z) + ")");
        if (b < z) throw InputError(where + ": a sample has ZBack " + std::to_string(b) + " < Z " + std::to_string(z));
    }
    Order o = order_of(px, n, nc);
    if (o == Order::Tidy) return n;
    if (fixed) ++*fixed;
    if (o == Order::Unsorted) {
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
    if (order_of(px, n, nc) != Order::Tidy) {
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
    if (order_of(px, n, nc) != Order::Tidy)
        throw Error(where + ": could not sort the deep samples into non-overlapping order");
    return n;
}

/// A DeepImage over the display window of @a spec from @a dd (over the
/// data window of @a spec), channels @a canonical taken by name (see
/// channel_map), samples made tidy.
DeepImage to_deep_image(const OIIO::ImageSpec& spec, const OIIO::DeepData& dd, const std::vector<std::string>& srcnames,
                        const std::vector<std::string>& canonical, const std::string& path, size_t* fixed = nullptr)
{
    const std::vector<int> map = channel_map(srcnames, canonical);
    const int nc = int(canonical.size());
    DeepImage img;
    img.width = spec.full_width;
    img.height = spec.full_height;
    img.channels = canonical;
    const size_t npix = size_t(img.width) * img.height;
    img.offset.assign(npix, 0);
    img.count.assign(npix, 0);
    std::vector<float> px;
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) {
            const size_t p = size_t(y) * img.width + x;
            const int sx = x + spec.full_x - spec.x, sy = y + spec.full_y - spec.y;
            img.offset[p] = std::uint32_t(img.sample_count());
            if (sx < 0 || sy < 0 || sx >= spec.width || sy >= spec.height) continue;
            const int64_t sp = int64_t(sy) * spec.width + sx;
            int n = dd.samples(sp);
            if (!n) continue;
            px.resize(size_t(n) * nc);
            for (int s = 0; s < n; ++s)
                for (int c = 0; c < nc; ++c) px[size_t(s) * nc + c] = map[c] < 0 ? 0.0f : dd.deep_value(sp, map[c], s);
            n = tidy_pixel(px, n, canonical,
                           file_message(path, "pixel (" + std::to_string(x) + ", " + std::to_string(y) + ")"), fixed);
            if (img.sample_count() + size_t(n) > 0xffffffffull)
                throw InputError(file_message(path, "more than 4 billion deep samples"));
            img.count[p] = std::uint32_t(n);
            img.data.insert(img.data.end(), px.begin(), px.begin() + size_t(n) * nc);
        }
    return img;
}

/// A deep float ImageBuf (data window = display window, origin 0) holding @a d.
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

DeepImage from_deep_buf(const OIIO::ImageBuf& buf, const std::string& path, size_t* fixed)
{
    return to_deep_image(buf.spec(), *buf.deepdata(), buf.spec().channelnames, buf.spec().channelnames, path, fixed);
}

/// A deep input, canonical, as its own file says (channels in its order).
struct DeepInput {
    Loaded file;
    std::vector<std::string> names;  ///< canonical names
};

DeepInput open_deep(const std::string& path)
{
    DeepInput in{load(path), {}};
    if (!in.file.deep) throw InputError(file_message(path, "not a deep image"));
    in.names = canonical_names(in.file);
    return in;
}

DeepImage canonical(const DeepInput& in, const std::vector<std::string>& names)
{
    return to_deep_image(in.file.spec, in.file.deepdata, in.file.spec.channelnames, names, in.file.path);
}

void check_same_display(const DeepInput& a, const DeepInput& b)
{
    if (!same_display(a.file.spec, b.file.spec))
        throw InputError(a.file.path + " and " + b.file.path +
                         " have different resolutions: " + size_text(a.file.spec) + " and " + size_text(b.file.spec));
}

// ---- flat ----------------------------------------------------------------------

/// A flat float ImageBuf over the display window (origin moved to 0, 0).
OIIO::ImageBuf flat_display(Loaded& L)
{
    OIIO::ROI full = L.flat.roi_full();
    OIIO::ImageBuf out = checked(OIIO::ImageBufAlgo::crop(L.flat, full), L.path, "crop");
    out.set_origin(0, 0);
    out.set_full(0, full.width(), 0, full.height(), 0, 1);
    return out;
}

Image to_image(const OIIO::ImageBuf& buf, const std::string& path)
{
    const OIIO::ROI roi = buf.roi();
    std::vector<std::string> names = buf.spec().channelnames;
    Image img(roi.width(), roi.height(), names);
    if (!buf.get_pixels(roi, OIIO::TypeDesc::FLOAT, img.data.data()))
        throw IoError(file_message(path, "could not read pixels back: " + oiio_message(buf.geterror())));
    return img;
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

/// Light passes: every prefix with .R, .G and .B, in channel order.
std::vector<std::string> passes_of(const std::vector<std::string>& names)
{
    std::vector<std::string> out;
    for (const std::string& n : names) {
        if (n.size() < 3 || n.compare(n.size() - 2, 2, ".R") != 0) continue;
        const std::string base = n.substr(0, n.size() - 2);
        if (index_of(names, base + ".G") >= 0 && index_of(names, base + ".B") >= 0 && index_of(out, base) < 0)
            out.push_back(base);
    }
    return out;
}

OIIO::ImageBuf renamed(const OIIO::ImageBuf& src, std::vector<int> order, std::vector<std::string> names,
                       std::vector<float> values, const std::string& path)
{
    return checked(OIIO::ImageBufAlgo::channels(src, int(order.size()), order, values, names), path, "channels");
}

/// The plate as a linear premultiplied RGBA float buffer of @a w x @a h.
OIIO::ImageBuf plate_rgba(const std::string& plate, int w, int h)
{
    const Image img = read_image(plate, /*linearize_srgb=*/true);
    OIIO::ImageBuf buf = to_buf(img);
    int r = img.channel_index("R"), g = img.channel_index("G"), b = img.channel_index("B");
    if (r < 0 || g < 0 || b < 0) {
        int y = img.channel_index("Y");
        if (y < 0) y = 0;
        r = g = b = y;
    }
    const int a = img.channel_index("A");
    OIIO::ImageBuf rgba = renamed(buf, {r, g, b, a}, {"R", "G", "B", "A"}, {0, 0, 0, 1}, plate);
    if (img.width != w || img.height != h)
        rgba = checked(OIIO::ImageBufAlgo::resize(rgba, "", 0.0f, OIIO::ROI(0, w, 0, h, 0, 1, 0, 4)), plate, "resize");
    return rgba;
}

void check_grades(const std::string& in, const std::vector<PassGrade>& grades, const std::vector<std::string>& passes,
                  bool packed)
{
    std::set<std::string> seen;
    for (const PassGrade& g : grades) {
        if (index_of(passes, g.name) < 0) {
            std::string msg = "no light pass named '" + g.name + "' (";
            msg += packed ? "an RGB-packed image: its passes are R, G, B" : "passes: " + join(passes);
            throw InputError(file_message(in, msg + ")"));
        }
        if (!seen.insert(g.name).second) throw InputError(file_message(in, "pass '" + g.name + "' is graded twice"));
        for (float v : {g.color[0], g.color[1], g.color[2], g.intensity})
            if (!std::isfinite(v) || v < 0)
                throw InputError(
                    file_message(in, "pass '" + g.name + "': colour and intensity must be finite and >= 0"));
    }
}

} // namespace

// ---- comp ----------------------------------------------------------------------

std::vector<std::string> light_passes(const std::string& path)
{
    Loaded L = load(path);
    if (L.deep) throw InputError(file_message(path, "is a deep image; flatten it first (cumulo deep flatten)"));
    return passes_of(L.spec.channelnames);
}

Image comp(const std::string& in, const std::vector<PassGrade>& grades, const std::string& plate)
{
    Loaded L = load(in);
    if (L.deep) throw InputError(file_message(in, "is a deep image; flatten it first (cumulo deep flatten)"));
    const OIIO::ImageBuf src = flat_display(L);
    const std::vector<std::string>& names = src.spec().channelnames;
    std::vector<std::string> passes = passes_of(names);
    const bool packed = passes.empty();
    if (packed) {
        if (index_of(names, "R") < 0 || index_of(names, "G") < 0 || index_of(names, "B") < 0)
            throw InputError(file_message(in,
                                          "no light passes (<name>.R/.G/.B) and no R, G, B to use as an "
                                          "RGB pack (channels: " +
                                              join(names) + ")"));
        passes = {"R", "G", "B"};
    }
    check_grades(in, grades, passes, packed);
    if (!plate.empty()) {
        std::error_code ec;
        if (!fs::exists(plate, ec)) throw IoError(file_message(plate, "no such file (the plate)"));
    }

    const OIIO::ROI roi = src.roi();
    OIIO::ImageBuf sum = OIIO::ImageBufAlgo::zero(OIIO::ROI(roi.xbegin, roi.xend, roi.ybegin, roi.yend, 0, 1, 0, 3));
    std::vector<OIIO::ImageBuf> layers;
    for (const std::string& pass : passes) {
        float k[3] = {1.0f, 1.0f, 1.0f};
        for (const PassGrade& g : grades)
            if (g.name == pass)
                for (int c = 0; c < 3; ++c) k[c] = g.color[c] * g.intensity;
        std::vector<int> order = packed ? std::vector<int>(3, index_of(names, pass))
                                        : std::vector<int>{index_of(names, pass + ".R"), index_of(names, pass + ".G"),
                                                           index_of(names, pass + ".B")};
        OIIO::ImageBuf rgb = renamed(src, order, {"R", "G", "B"}, {}, in);
        rgb = checked(OIIO::ImageBufAlgo::mul(rgb, OIIO::cspan<float>(k, 3)), in, "mul");
        sum = checked(OIIO::ImageBufAlgo::add(sum, rgb), in, "add");
        if (!packed) layers.push_back(renamed(rgb, {0, 1, 2}, {pass + ".R", pass + ".G", pass + ".B"}, {}, in));
    }
    // Alpha is the render's: regrading light does not change coverage.
    const int a = index_of(names, "A");
    OIIO::ImageBuf alpha = a >= 0 ? renamed(src, {a}, {"A"}, {}, in) : renamed(sum, {-1}, {"A"}, {1.0f}, in);
    OIIO::ImageBuf out = checked(OIIO::ImageBufAlgo::channel_append(sum, alpha), in, "channel_append");
    out.specmod().alpha_channel = 3;
    if (!plate.empty()) {
        const OIIO::ImageBuf bg = plate_rgba(plate, roi.width(), roi.height());
        out = checked(OIIO::ImageBufAlgo::over(out, bg), plate, "over");
    }
    for (const OIIO::ImageBuf& layer : layers)
        out = checked(OIIO::ImageBufAlgo::channel_append(out, layer), in, "channel_append");
    const int z = index_of(names, "Z");
    if (z >= 0)
        out = checked(OIIO::ImageBufAlgo::channel_append(out, renamed(src, {z}, {"Z"}, {}, in)), in, "channel_append");
    return to_image(out, in);
}

// ---- deep ----------------------------------------------------------------------

DeepImage read_deep_exr(const std::string& path, std::size_t* untidy_pixels)
{
    DeepInput in = open_deep(path);
    if (untidy_pixels) *untidy_pixels = 0;
    return to_deep_image(in.file.spec, in.file.deepdata, in.file.spec.channelnames, in.names, path, untidy_pixels);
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

namespace {

/// The flattened canonical deep image, float, over the display window.
Image flatten_image(const DeepImage& d, const std::string& path)
{
    const OIIO::ImageBuf deep = to_deep_buf(d);
    OIIO::ImageBuf flat = checked(OIIO::ImageBufAlgo::flatten(deep), path, "flatten");
    // A flat image has no use for a flattened ZBack.
    std::vector<int> order;
    std::vector<std::string> names;
    for (int c = 0; c < flat.nchannels(); ++c)
        if (flat.spec().channelnames[size_t(c)] != "ZBack") {
            order.push_back(c);
            names.push_back(flat.spec().channelnames[size_t(c)]);
        }
    return to_image(renamed(flat, order, names, {}, path), path);
}

void write_deep(const std::string& out, const DeepImage& img, const std::string& history)
{
    if (!is_tidy(img)) throw Error(file_message(out, "internal error: deep samples are not tidy"));
    DeepExrOptions o;
    o.attributes = {{"cumulo/comp", history}};
    write_deep_exr(out, img, o);
}

ExrOptions float_exr()
{
    ExrOptions o;
    o.half = false;
    return o;
}

} // namespace

Image deep_flatten(const std::string& in)
{
    DeepInput d = open_deep(in);
    return flatten_image(canonical(d, d.names), in);
}

void deep_flatten(const std::string& in, const std::string& out) { write_exr(out, deep_flatten(in), float_exr()); }

void deep_merge(const std::vector<std::string>& inputs, const std::string& out, bool occlusion_cull)
{
    if (inputs.size() < 2)
        throw InputError("deep merge needs at least two inputs, got " + std::to_string(inputs.size()));
    std::vector<DeepInput> in;
    for (const std::string& p : inputs) in.push_back(open_deep(p));
    std::set<std::string> first(in[0].names.begin(), in[0].names.end());
    for (size_t i = 1; i < in.size(); ++i) {
        check_same_display(in[0], in[i]);
        if (std::set<std::string>(in[i].names.begin(), in[i].names.end()) != first)
            throw InputError(in[0].file.path + " and " + in[i].file.path +
                             " have different channels: " + join(in[0].names, ",") + " and " + join(in[i].names, ","));
    }
    // All inputs in the first one's channel order, float, display window.
    OIIO::ImageBuf acc = to_deep_buf(canonical(in[0], in[0].names));
    std::string history = "deep_merge" + std::string(occlusion_cull ? " --occlusion-cull " : " ") + inputs[0];
    for (size_t i = 1; i < in.size(); ++i) {
        const OIIO::ImageBuf next = to_deep_buf(canonical(in[i], in[0].names));
        acc = checked(OIIO::ImageBufAlgo::deep_merge(acc, next, occlusion_cull), inputs[i], "deep_merge");
        history += " " + inputs[i];
    }
    // OIIO splits and sorts where both inputs have samples; check every pixel
    // before claiming TIDY (from_deep_buf repairs what is not).
    write_deep(out, from_deep_buf(acc, out, nullptr), history);
}

void deep_holdout(const std::string& src, const std::string& holdout, const std::string& out)
{
    DeepInput s = open_deep(src), h = open_deep(holdout);
    check_same_display(s, h);
    const DeepImage S = canonical(s, s.names);
    const DeepImage H = canonical(h, h.names);
    // Nuke's DeepHoldout: the flat image of src as seen through holdout.
    // Every src sample is composited front to back with its own alpha (so
    // src's self-occlusion is kept) and weighted by the holdout's
    // transmittance at the sample's middle depth, a holdout volume sample
    // [Z, ZBack) of alpha α contributing (1 − α)^x over the fraction x of it
    // in front ("Interpreting OpenEXR Deep Pixels"). OIIO's
    // ImageBufAlgo::deep_holdout only reacts to samples whose own alpha is 1,
    // so a cloud (whose samples never are) could not hold anything out.
    const size_t snc = S.channels.size(), hnc = H.channels.size();
    const size_t npix = size_t(S.width) * S.height;
    std::vector<std::string> names;
    for (size_t c = 0; c < snc; ++c)
        if (c != 4 && c != 5) names.push_back(S.channels[c]);
    names.push_back("Z");
    Image img(S.width, S.height, names);
    const size_t onc = names.size();
    for (size_t p = 0; p < npix; ++p) {
        const float* hs = H.data.data() + size_t(H.offset[p]) * hnc;
        const std::uint32_t hn = H.count[p];
        const float* ss = S.data.data() + size_t(S.offset[p]) * snc;
        float* o = img.data.data() + p * onc;
        double Ts = 1.0, wsum = 0.0, zsum = 0.0;
        for (std::uint32_t k = 0; k < S.count[p]; ++k) {
            const float* smp = ss + size_t(k) * snc;
            const float zmid = 0.5f * (smp[4] + smp[5]);
            double Th = 1.0;
            for (std::uint32_t j = 0; j < hn; ++j) {
                const float* q = hs + size_t(j) * hnc;
                const float z0 = q[4], z1 = q[5], a = std::min(q[3], 1.0f);
                if (zmid <= z0) break;  // sorted: the rest lies behind
                const double x = z1 > z0 ? std::min(1.0, double(zmid - z0) / double(z1 - z0)) : 1.0;
                Th *= x >= 1.0 ? 1.0 - a : std::pow(1.0 - double(a), x);
            }
            const double w = Ts * Th;
            size_t oc = 0;
            for (size_t c = 0; c < snc; ++c)
                if (c != 4 && c != 5) o[oc++] += float(w * smp[c]);
            wsum += w * smp[3];
            zsum += w * smp[3] * zmid;
            Ts *= 1.0 - std::min(smp[3], 1.0f);
        }
        o[onc - 1] = wsum > 0.0 ? float(zsum / wsum) : 0.f;
    }
    write_exr(out, img, float_exr());
}

// ---- depth ---------------------------------------------------------------------

namespace {

/// Z and coverage of a flat or deep file, over its display window.
struct DepthPlanes {
    int width = 0, height = 0;
    std::vector<float> z, a;  ///< a < 0: no A channel
};

DepthPlanes depth_planes(const std::string& in)
{
    Loaded L = load(in);
    Image img;
    if (L.deep) {
        DeepInput d{std::move(L), {}};
        d.names = canonical_names(d.file);
        img = flatten_image(canonical(d, d.names), in);
    } else {
        img = to_image(flat_display(L), in);
    }
    const int zc = img.channel_index("Z"), ac = img.channel_index("A");
    if (zc < 0) throw InputError(file_message(in, "no Z channel (channels: " + join(img.channels) + ")"));
    DepthPlanes P;
    P.width = img.width;
    P.height = img.height;
    const size_t n = size_t(img.width) * img.height;
    P.z.resize(n);
    P.a.resize(n);
    for (size_t i = 0; i < n; ++i) {
        const float z = img.data[i * img.channels.size() + size_t(zc)];
        P.z[i] = z;
        // Without A, covered means a finite depth that is neither the
        // renderer's empty 0 nor OIIO's empty 1e30.
        P.a[i] = ac >= 0 ? img.data[i * img.channels.size() + size_t(ac)]
                         : (std::isfinite(z) && z > 0.0f && z < 1e30f ? 1.0f : 0.0f);
    }
    return P;
}

std::pair<float, float> range_of(const DepthPlanes& P)
{
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (size_t i = 0; i < P.z.size(); ++i)
        if (P.a[i] > 0.0f && std::isfinite(P.z[i])) {
            lo = std::min(lo, P.z[i]);
            hi = std::max(hi, P.z[i]);
        }
    if (!(lo <= hi)) return {0.0f, 0.0f};
    return {lo, hi};
}

} // namespace

std::pair<float, float> depth_range(const std::string& in) { return range_of(depth_planes(in)); }

Image depth(const std::string& in, bool normalized)
{
    const DepthPlanes P = depth_planes(in);
    const auto [lo, hi] = range_of(P);
    Image out(P.width, P.height, {normalized ? "Y" : "Z", "A"});
    // A masked min/max and a "where" have no ImageBufAlgo equivalent.
    for (size_t i = 0; i < P.z.size(); ++i) {
        const bool covered = P.a[i] > 0.0f && std::isfinite(P.z[i]);
        float v = 0.0f;
        if (covered) v = !normalized ? P.z[i] : (hi > lo ? (hi - P.z[i]) / (hi - lo) : 1.0f);
        out.data[2 * i] = v;
        out.data[2 * i + 1] = std::clamp(P.a[i], 0.0f, 1.0f);
    }
    return out;
}

} // namespace cumulo::io
