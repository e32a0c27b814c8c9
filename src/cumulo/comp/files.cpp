/// @file files.cpp
/// @brief Compositing on files: read over the display window, call the
///        image operation, name the file in its errors (see comp/files.h).
#include "cumulo/comp/files.h"
#include "../io/oiio_message.h"
#include "../io/open_image.h"
#include "cumulo/comp/depth.h"
#include "cumulo/comp/flatten.h"
#include "cumulo/comp/merge.h"
#include "cumulo/comp/tidy.h"
#include "cumulo/error.h"
#include "cumulo/memory.h"
#include "cumulo/io/exr_attributes.h"
#include "cumulo/io/image_io.h"
#include "detail.h"

#include <OpenImageIO/deepdata.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <filesystem>

namespace fs = std::filesystem;

namespace cumulo::comp {

using io::DeepImage;
using io::Image;
using io::detail::oiio_message;

namespace {

/// The errors of @a f (an image operation on the file @a path) with the
/// file's name in front, of the same class.
template <class F>
auto naming(const std::string& path, F&& f) -> decltype(f())
{
    try {
        return f();
    } catch (const InputError& e) {
        throw InputError(file_message(path, e.what()));
    } catch (const ParseError& e) {
        throw ParseError(file_message(path, e.what()));
    } catch (const IoError& e) {
        throw IoError(file_message(path, e.what()));
    } catch (const Error& e) {
        throw Error(file_message(path, e.what()));
    }
}

std::string size_text(const OIIO::ImageSpec& s)
{
    std::string t = std::to_string(s.full_width) + "x" + std::to_string(s.full_height);
    if (s.full_x || s.full_y) t += " at (" + std::to_string(s.full_x) + ", " + std::to_string(s.full_y) + ")";
    return t;
}

/// An open file: its spec, and the deep samples or flat pixels.
struct Loaded {
    std::string path;
    OIIO::ImageSpec spec;
    bool deep = false;
    OIIO::DeepData deepdata;  ///< deep: over the data window
    OIIO::ImageBuf flat;      ///< flat: float, over the data window
};

Loaded load(const std::string& path)
{
    auto in = io::detail::open_image(path);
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
    if (L.spec.full_width <= 0 || L.spec.full_height <= 0) {
        in->close();
        throw IoError(file_message(path, "empty display window"));
    }
    // What the read will take must fit in memory (io::check_image_file
    // has already refused a deep window its file could not hold), and so
    // must the image made over the display window, which no file size
    // bounds (a 5 KB deep file may claim 200000x200000: a display window
    // larger than the data is legitimate).
    const std::uint64_t pixels = std::uint64_t(L.spec.width) * std::uint64_t(L.spec.height);
    const std::uint64_t per_pixel = L.deep
        ? 16 + 8 * std::uint64_t(L.spec.nchannels)
        : 4 * std::uint64_t(L.spec.nchannels) + L.spec.pixel_bytes(/*native=*/true);  // + read_as_float's copy
    const std::uint64_t display = std::uint64_t(L.spec.full_width) * std::uint64_t(L.spec.full_height);
    const std::uint64_t per_display_pixel = (L.deep ? 8 : 0) + 4 * std::uint64_t(L.spec.nchannels);
    try {
        check_memory(double(pixels) * double(per_pixel) + double(display) * double(per_display_pixel),
                     file_message(path,
                                  "reading " + std::to_string(L.spec.width) + "x" + std::to_string(L.spec.height) +
                                      " pixels over a " + size_text(L.spec) + " display window"),
                     "are the file's data and display windows right?");
    } catch (...) {
        in->close();
        throw;
    }
    bool ok;
    if (L.deep) {
        ok = in->read_native_deep_image(0, 0, L.deepdata);
    } else {
        OIIO::ImageSpec fs = L.spec;
        fs.set_format(OIIO::TypeDesc::FLOAT);
        fs.channelformats.clear();
        L.flat.reset(fs, OIIO::InitializePixels::No);
        ok = io::detail::read_as_float(*in, static_cast<float*>(L.flat.localpixels()));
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

void check_same_display(const Loaded& a, const Loaded& b)
{
    const OIIO::ImageSpec &s = a.spec, &t = b.spec;
    if (s.full_x != t.full_x || s.full_y != t.full_y || s.full_width != t.full_width || s.full_height != t.full_height)
        throw InputError(a.path + " and " + b.path + " have different resolutions: " + size_text(s) + " and " +
                         size_text(t));
}

/// A flat file's pixels over its display window (origin moved to 0, 0).
Image flat_display(const Loaded& L)
{
    return naming(L.path, [&] {
        return detail::to_image(detail::checked(OIIO::ImageBufAlgo::crop(L.flat, L.flat.roi_full()), "crop"));
    });
}

/// The samples of a deep file over its display window, channels and
/// samples as the file has them (not yet canonical).
DeepImage display_samples(const Loaded& L)
{
    const OIIO::ImageSpec& spec = L.spec;
    const OIIO::DeepData& dd = L.deepdata;
    const int nc = spec.nchannels;
    DeepImage img;
    img.width = spec.full_width;
    img.height = spec.full_height;
    img.channels = spec.channelnames;
    const size_t npix = size_t(img.width) * img.height;
    img.offset.assign(npix, 0);
    img.count.assign(npix, 0);
    std::uint64_t total = 0;
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) {
            const size_t p = size_t(y) * img.width + x;
            const int sx = x + spec.full_x - spec.x, sy = y + spec.full_y - spec.y;
            img.offset[p] = std::uint32_t(total);
            if (sx < 0 || sy < 0 || sx >= spec.width || sy >= spec.height) continue;
            img.count[p] = std::uint32_t(dd.samples(int64_t(sy) * spec.width + sx));
            total += img.count[p];
            if (total > 0xffffffffull) throw InputError(file_message(L.path, "more than 4 billion deep samples"));
        }
    img.data.resize(size_t(total) * nc);
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) {
            const size_t p = size_t(y) * img.width + x;
            if (!img.count[p]) continue;
            const int64_t sp = int64_t(y + spec.full_y - spec.y) * spec.width + (x + spec.full_x - spec.x);
            float* out = img.data.data() + size_t(img.offset[p]) * nc;
            for (std::uint32_t s = 0; s < img.count[p]; ++s)
                for (int c = 0; c < nc; ++c) out[size_t(s) * nc + c] = dd.deep_value(sp, c, int(s));
        }
    return img;
}

/// A deep file: its spec (for its display window) and canonical samples.
struct DeepFile {
    Loaded file;
    DeepImage image;
};

/// The deep file @a L, canonical; InputError for a flat one.
DeepFile deep_file(Loaded L, std::size_t* untidy_pixels = nullptr)
{
    if (!L.deep) throw InputError(file_message(L.path, "not a deep image"));
    DeepImage samples = display_samples(L);
    L.deepdata.free();
    DeepFile d{std::move(L), {}};
    d.image = naming(d.file.path, [&] { return tidy(std::move(samples), untidy_pixels); });
    return d;
}

DeepFile open_deep(const std::string& path, std::size_t* untidy_pixels = nullptr)
{
    return deep_file(load(path), untidy_pixels);
}

/// A float EXR's options, with the attributes of @a source an image made
/// from it pixel for pixel carries (its camera: io::carried_attributes).
io::ExrOptions float_exr(const std::string& source)
{
    io::ExrOptions o;
    o.half = false;
    o.typed_attributes = io::carried_attributes(io::read_exr_attributes(source));
    return o;
}

} // namespace

Image read_flat(const std::string& path)
{
    const Loaded L = load(path);
    if (L.deep) throw InputError(file_message(path, "is a deep image; flatten it first (cumulo deep flatten)"));
    return flat_display(L);
}

DeepImage read_deep(const std::string& path, std::size_t* untidy_pixels)
{
    return std::move(open_deep(path, untidy_pixels).image);
}

std::vector<std::string> light_passes(const std::string& path)
{
    Loaded L = load(path);
    if (L.deep) throw InputError(file_message(path, "is a deep image; flatten it first (cumulo deep flatten)"));
    Image names;  // light_passes() reads the channel names only
    names.channels = L.spec.channelnames;
    return light_passes(names);
}

Image regrade(const std::string& path, const std::vector<Grade>& grades, const Image* plate)
{
    const Image image = read_flat(path);
    return naming(path, [&] { return regrade(image, grades, plate); });
}

Image deep_flatten(const std::string& path)
{
    const DeepFile d = open_deep(path);
    return naming(path, [&] { return deep_flatten(d.image); });
}

void deep_flatten(const std::string& path, const std::string& out)
{
    io::write_exr(out, deep_flatten(path), float_exr(path));
}

DeepImage deep_merge(const std::vector<std::string>& paths, bool occlusion_cull)
{
    if (paths.size() < 2) throw InputError("deep merge needs at least two inputs, got " + std::to_string(paths.size()));
    std::vector<DeepFile> in;
    for (const std::string& p : paths) in.push_back(open_deep(p));
    for (size_t i = 1; i < in.size(); ++i) {
        check_same_display(in[0].file, in[i].file);
        check_matching(in[0].image, paths[0], in[i].image, paths[i], /*same_channels=*/true);
    }
    std::vector<const DeepImage*> images;
    for (const DeepFile& d : in) images.push_back(&d.image);
    return naming(detail::join(paths), [&] { return deep_merge(images, occlusion_cull); });
}

void deep_merge(const std::vector<std::string>& paths, const std::string& out, bool occlusion_cull)
{
    const DeepImage merged = deep_merge(paths, occlusion_cull);
    if (!is_tidy(merged)) throw Error(file_message(out, "internal error: deep samples are not tidy"));
    io::DeepExrOptions o;
    // The first input's camera, as Nuke's DeepMerge passes one input's metadata.
    o.typed_attributes = io::carried_attributes(io::read_exr_attributes(paths[0]));
    o.attributes = {
        {"cumulo/comp",
         "deep_merge" + std::string(occlusion_cull ? " --occlusion-cull " : " ") + detail::join(paths, " ")}};
    io::write_deep_exr(out, merged, o);
}

Image deep_flatten_held_out(const std::string& source, const std::string& holdout)
{
    const DeepFile s = open_deep(source), h = open_deep(holdout);
    check_same_display(s.file, h.file);
    return naming(source, [&] { return deep_flatten_held_out(s.image, h.image); });
}

void deep_flatten_held_out(const std::string& source, const std::string& holdout, const std::string& out)
{
    io::write_exr(out, deep_flatten_held_out(source, holdout), float_exr(source));
}

namespace {

/// The flat image whose depth a file has: the file, or a deep file flattened.
Image depth_source(const std::string& path)
{
    Loaded L = load(path);
    if (!L.deep) return flat_display(L);
    const DeepFile d = deep_file(std::move(L));
    return naming(path, [&] { return deep_flatten(d.image); });
}

} // namespace

Image depth(const std::string& path, bool normalized)
{
    const Image image = depth_source(path);
    return naming(path, [&] { return depth(image, normalized); });
}

std::pair<float, float> depth_range(const std::string& path)
{
    const Image image = depth_source(path);
    return naming(path, [&] { return depth_range(image); });
}

} // namespace cumulo::comp
