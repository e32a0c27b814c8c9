/// @file image_io.cpp
/// @brief Image files through OpenImageIO: 8-bit sRGB PNG previews, any
///        image read as float, and gobos. Kept apart from image.cpp so that
///        cumulo._core does not link OIIO (and its ~260 libraries, 0.2 s to
///        load): a render that writes only EXRs never loads it.
#include "cumulo/io/image_io.h"
#include "cumulo/io/atomic_file.h"
#include "cumulo/error.h"
#include "oiio_message.h"
#include "pixels.h"

#include <OpenImageIO/imageio.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <memory>

namespace fs = std::filesystem;
namespace OIIO = OIIO_NAMESPACE;

namespace cumulo::io {

using detail::check_image;
using detail::is_alpha_name;
using detail::is_depth_channel;
using detail::oiio_message;
using detail::srgb_decode;
using detail::srgb_encode;

namespace {

/// Writes @a pixels (of type @a format, interleaved as @a spec says) to @a path
/// with the OIIO plugin @a plugin: first to a hidden temporary file in the same
/// folder, then renamed over @a path, so a reader never sees half a file.
void write_atomically(const std::string& path, const char* plugin, const OIIO::ImageSpec& spec, OIIO::TypeDesc format,
                      const void* pixels)
{
    const fs::path tmp = temporary_for(path);
    // The plugin is chosen by name: the temporary file's extension means nothing to OIIO.
    auto out = OIIO::ImageOutput::create(plugin);
    if (!out)
        throw IoError(file_message(path, "no OpenImageIO writer for " + std::string(plugin) + ": " + oiio_message({})));
    bool ok = out->open(tmp.string(), spec);
    if (ok) ok = out->write_image(format, pixels);
    std::string msg = ok ? std::string() : oiio_message(out->geterror());
    // close() flushes: a full disk shows here.
    if (!out->close() && ok) {
        ok = false;
        msg = oiio_message(out->geterror());
    }
    out.reset();
    if (!ok) {
        discard_temporary(tmp);
        throw IoError(file_message(path, "could not write: " + msg));
    }
    commit_temporary(tmp, path);
}

} // namespace

void write_png(const std::string& path, const Image& image, const float background[3])
{
    check_image(path, image);
    const int r = image.channel_index("R"), g = image.channel_index("G"), b = image.channel_index("B");
    if (r < 0 || g < 0 || b < 0) throw InputError(file_message(path, "a PNG preview needs channels R, G and B"));
    const int a = image.channel_index("A");
    const int src[3] = {r, g, b};

    const size_t npix = size_t(image.width) * size_t(image.height);
    const size_t nch = image.channels.size();
    std::vector<uint8_t> pixels(npix * 3);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, npix, 8192), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t i = r.begin(); i != r.end(); ++i) {
            const float* p = &image.data[i * nch];
            float alpha = a >= 0 ? p[a] : 1.0f;
            if (!std::isfinite(alpha)) alpha = 1.0f;
            alpha = std::clamp(alpha, 0.0f, 1.0f);
            for (int c = 0; c < 3; ++c) {
                // Premultiplied "over": colour + (1 - alpha) * background.
                const float linear = p[src[c]] + (1.0f - alpha) * background[c];
                pixels[i * 3 + c] = uint8_t(std::lround(srgb_encode(linear) * 255.0f));
            }
        }
    });

    OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
    spec.channelnames = {"R", "G", "B"};
    spec.attribute("oiio:ColorSpace", "sRGB");
    write_atomically(path, "png", spec, OIIO::TypeDesc::UINT8, pixels.data());
}

Image read_image(const std::string& path, bool linearize_srgb)
{
    std::error_code ec;
    if (!fs::exists(path, ec)) throw IoError(file_message(path, "no such file"));
    if (fs::is_directory(path, ec)) throw IoError(file_message(path, "is a directory, not an image"));

    // Keep unassociated alpha as the file has it (PNG, some TIFFs): OIIO would
    // otherwise premultiply the sRGB-encoded values, before linearization.
    // We linearize first and premultiply after, below.
    OIIO::ImageSpec config;
    config.attribute("oiio:UnassociatedAlpha", 1);
    auto in = OIIO::ImageInput::open(path, &config);
    if (!in) throw IoError(file_message(path, "cannot read image: " + oiio_message({})));
    const OIIO::ImageSpec& spec = in->spec();
    if (spec.deep) {
        in->close();
        throw IoError(file_message(path, "deep images are not supported"));
    }
    if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0) {
        in->close();
        throw IoError(file_message(path, "image has no pixels"));
    }
    if (spec.depth > 1) {
        in->close();
        throw IoError(file_message(path, "volume images are not supported"));
    }

    std::vector<std::string> names = spec.channelnames;
    names.resize(size_t(spec.nchannels));
    for (int c = 0; c < spec.nchannels; ++c)
        if (names[size_t(c)].empty()) names[size_t(c)] = "channel" + std::to_string(c);
    Image image(spec.width, spec.height, names);
    // A truncated file makes read_image return false.
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, image.data.data())) {
        const std::string msg = oiio_message(in->geterror());
        in->close();
        throw IoError(file_message(path, "unreadable or truncated image: " + msg));
    }

    int alpha = spec.alpha_channel;
    if (alpha < 0 || alpha >= spec.nchannels) alpha = image.channel_index("A");
    const bool unassociated = spec.get_int_attribute("oiio:UnassociatedAlpha", 0) != 0;
    const OIIO::TypeDesc::BASETYPE base = OIIO::TypeDesc::BASETYPE(spec.format.basetype);
    const bool integer8or16 = base == OIIO::TypeDesc::UINT8 || base == OIIO::TypeDesc::UINT16 ||
        base == OIIO::TypeDesc::INT8 || base == OIIO::TypeDesc::INT16;
    std::string colorspace = spec.get_string_attribute("oiio:ColorSpace");
    std::transform(colorspace.begin(), colorspace.end(), colorspace.begin(),
                   [](unsigned char ch) { return char(std::tolower(ch)); });
    // Integer files are sRGB-encoded unless they say they are linear.
    const bool linearize = linearize_srgb && integer8or16 && colorspace != "linear";
    in->close();

    const size_t npix = size_t(image.width) * size_t(image.height);
    const size_t nch = image.channels.size();
    for (size_t i = 0; i < npix; ++i) {
        float* p = &image.data[i * nch];
        for (size_t c = 0; c < nch; ++c) {
            if (int(c) == alpha || is_alpha_name(image.channels[c]) || is_depth_channel(image.channels[c])) continue;
            if (linearize) p[c] = srgb_decode(p[c]);
            if (unassociated && alpha >= 0) p[c] *= p[alpha];
        }
    }
    return image;
}

Gobo read_gobo(const std::string& path, bool use_alpha)
{
    const Image image = read_image(path, /*linearize_srgb=*/true);
    Gobo gobo;
    gobo.width = image.width;
    gobo.height = image.height;
    const size_t npix = size_t(image.width) * size_t(image.height);
    const size_t nch = image.channels.size();
    gobo.data.resize(npix);

    int alpha = image.channel_index("A");
    if (alpha < 0)
        for (size_t c = 0; c < nch; ++c)
            if (is_alpha_name(image.channels[c])) {
                alpha = int(c);
                break;
            }
    const int r = image.channel_index("R"), g = image.channel_index("G"), b = image.channel_index("B");
    // One channel that carries the picture when there is no R,G,B: "Y" (grey
    // and grey+alpha files), else the first channel that is not alpha.
    int single = image.channel_index("Y");
    if (single < 0)
        for (size_t c = 0; c < nch; ++c)
            if (int(c) != alpha) {
                single = int(c);
                break;
            }
    if (single < 0) single = 0;  // a lone alpha channel: it is the picture

    // use_alpha without an alpha channel falls back to luminance rather than
    // failing: a gobo painted as a plain grey or colour image still works.
    const bool from_alpha = use_alpha && alpha >= 0;
    for (size_t i = 0; i < npix; ++i) {
        const float* p = &image.data[i * nch];
        float v;
        if (from_alpha) v = p[alpha];
        else if (r >= 0 && g >= 0 && b >= 0) v = 0.2126f * p[r] + 0.7152f * p[g] + 0.0722f * p[b];
        else v = p[single];
        gobo.data[i] = std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f;
    }
    return gobo;
}

} // namespace cumulo::io
