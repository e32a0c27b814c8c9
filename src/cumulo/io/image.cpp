/// @file image.cpp
/// @brief Float images and their files through OpenImageIO: multi-channel EXR,
///        8-bit sRGB PNG previews, and gobos.
#include "cumulo/io/image.h"
#include "cumulo/io/atomic_file.h"
#include "cumulo/error.h"

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <OpenEXR/ImfThreading.h>
#include <OpenImageIO/imageio.h>
#include <Imath/half.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <set>
#include <unistd.h>

namespace fs = std::filesystem;
namespace OIIO = OIIO_NAMESPACE;

namespace cumulo::io {

Image::Image(int w, int h, std::vector<std::string> names)
    : width(w), height(h), channels(std::move(names))
{
    if (w < 0 || h < 0)
        throw InputError("image size must not be negative (" + std::to_string(w) + " x " +
                         std::to_string(h) + ")");
    data.assign(size_t(w) * size_t(h) * channels.size(), 0.0f);
}

int Image::channel_index(const std::string& name) const
{
    for (size_t i = 0; i < channels.size(); ++i)
        if (channels[i] == name) return int(i);
    return -1;
}

namespace {

// ---- the sRGB transfer curve (IEC 61966-2-1) --------------------------------

float srgb_encode(float linear)
{
    if (!(linear > 0.0f)) return 0.0f;  // also NaN
    if (linear >= 1.0f) return 1.0f;
    return linear <= 0.0031308f ? 12.92f * linear
                                : 1.055f * std::pow(linear, 1.0f / 2.4f) - 0.055f;
}

float srgb_decode(float encoded)
{
    if (encoded <= 0.04045f) return encoded / 12.92f;
    return std::pow((encoded + 0.055f) / 1.055f, 2.4f);
}

bool is_depth_channel(const std::string& name)
{
    if (name == "Z" || name == "ZBack") return true;
    return name.size() >= 2 && name.compare(name.size() - 2, 2, ".Z") == 0;
}

bool is_alpha_name(const std::string& name)
{
    if (name == "A" || name == "a" || name == "Alpha" || name == "alpha") return true;
    return name.size() >= 2 && name.compare(name.size() - 2, 2, ".A") == 0;
}

/// Message from an OIIO object, or the global one, never empty.
template <typename T>
std::string oiio_error(const T* obj)
{
    std::string msg = obj ? obj->geterror() : std::string();
    if (msg.empty()) msg = OIIO::geterror();
    if (msg.empty()) msg = "unknown OpenImageIO error";
    // OIIO sometimes ends its messages with a newline; the CLI wants one line.
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == '\r')) msg.pop_back();
    for (char& c : msg)
        if (c == '\n') c = ' ';
    return msg;
}

void check_image(const std::string& path, const Image& image)
{
    if (image.width <= 0 || image.height <= 0)
        throw InputError(file_message(path, "cannot write an empty image (" +
                                                std::to_string(image.width) + " x " +
                                                std::to_string(image.height) + ")"));
    if (image.channels.empty()) throw InputError(file_message(path, "cannot write an image without channels"));
    const size_t expected = size_t(image.width) * size_t(image.height) * image.channels.size();
    if (image.data.size() != expected)
        throw InputError(file_message(path, "image data has " + std::to_string(image.data.size()) +
                                                " values, " + std::to_string(image.width) + " x " +
                                                std::to_string(image.height) + " x " +
                                                std::to_string(image.channels.size()) + " = " +
                                                std::to_string(expected) + " expected"));
}

/// Writes @a pixels (of type @a format, interleaved as @a spec says) to @a path
/// with the OIIO plugin @a plugin: first to a hidden temporary file in the same
/// folder, then renamed over @a path, so a reader never sees half a file.
void write_atomically(const std::string& path, const char* plugin, const OIIO::ImageSpec& spec,
                      OIIO::TypeDesc format, const void* pixels)
{
    const fs::path tmp = temporary_for(path);
    // The plugin is chosen by name: the temporary file's extension means nothing to OIIO.
    auto out = OIIO::ImageOutput::create(plugin);
    if (!out) throw IoError(file_message(path, "no OpenImageIO writer for " + std::string(plugin) + ": " +
                                                   oiio_error<OIIO::ImageOutput>(nullptr)));
    bool ok = out->open(tmp.string(), spec);
    if (ok) ok = out->write_image(format, pixels);
    std::string msg = ok ? std::string() : oiio_error(out.get());
    // close() flushes: a full disk shows here.
    if (!out->close() && ok) {
        ok = false;
        msg = oiio_error(out.get());
    }
    out.reset();
    if (!ok) {
        discard_temporary(tmp);
        throw IoError(file_message(path, "could not write: " + msg));
    }
    commit_temporary(tmp, path);
}

} // namespace

void write_exr(const std::string& path, const Image& image, const ExrOptions& options)
{
    check_image(path, image);
    std::set<std::string> seen;
    for (const std::string& name : image.channels) {
        if (name.empty()) throw InputError(file_message(path, "empty channel name"));
        if (!seen.insert(name).second)
            throw InputError(file_message(path, "channel '" + name + "' appears twice"));
    }
    static const std::pair<const char*, Imf::Compression> kinds[] = {
        {"none", Imf::NO_COMPRESSION}, {"rle", Imf::RLE_COMPRESSION},   {"zips", Imf::ZIPS_COMPRESSION},
        {"zip", Imf::ZIP_COMPRESSION}, {"piz", Imf::PIZ_COMPRESSION},   {"pxr24", Imf::PXR24_COMPRESSION},
        {"b44", Imf::B44_COMPRESSION}, {"b44a", Imf::B44A_COMPRESSION}, {"dwaa", Imf::DWAA_COMPRESSION},
        {"dwab", Imf::DWAB_COMPRESSION}};
    Imf::Compression compression = Imf::NUM_COMPRESSION_METHODS;
    std::string known;
    for (const auto& [name, c] : kinds) {
        if (options.compression == name) compression = c;
        known += std::string(known.empty() ? "" : ", ") + name;
    }
    if (compression == Imf::NUM_COMPRESSION_METHODS)
        throw InputError(file_message(path, "unknown EXR compression '" + options.compression + "' (one of " + known + ")"));

    // Written through OpenEXR itself: OIIO's writer converted and
    // interleaved the channels on one thread (about 1 s for an HD frame of
    // 32 channels); OpenEXR converts float to half and compresses its
    // blocks of scanlines on its own thread pool (the output bytes do not
    // depend on the thread count). No wall-clock attribute is written, so
    // identical renders give identical files.
    const int threads = std::max(1, tbb::this_task_arena::max_concurrency());
    if (Imf::globalThreadCount() != threads) Imf::setGlobalThreadCount(threads);
    const fs::path tmp = temporary_for(path);
    const size_t nch = image.channels.size();
    try {
        Imf::Header header(image.width, image.height);
        header.compression() = compression;
        for (const auto& [key, value] : options.attributes) header.insert(key, Imf::StringAttribute(value));
        // OpenEXR writes a slice only in the file's own pixel type: the half
        // channels are converted here (in parallel), interleaved as given.
        std::vector<size_t> half_of(nch, size_t(-1));
        size_t nh = 0;
        for (size_t c = 0; c < nch; ++c)
            if (options.half && !is_depth_channel(image.channels[c])) half_of[c] = nh++;
        const size_t npix = size_t(image.width) * size_t(image.height);
        std::vector<Imath::half> halves(npix * nh);
        if (nh > 0)
            tbb::parallel_for(tbb::blocked_range<size_t>(0, npix, 4096), [&](const tbb::blocked_range<size_t>& r) {
                for (size_t i = r.begin(); i != r.end(); ++i)
                    for (size_t c = 0; c < nch; ++c)
                        if (half_of[c] != size_t(-1)) halves[i * nh + half_of[c]] = Imath::half(image.data[i * nch + c]);
            });
        Imf::FrameBuffer fb;
        const size_t xs = sizeof(float) * nch, ys = xs * size_t(image.width);
        const size_t hxs = sizeof(Imath::half) * nh, hys = hxs * size_t(image.width);
        for (size_t c = 0; c < nch; ++c) {
            const std::string& name = image.channels[c];
            const bool half = half_of[c] != size_t(-1);
            header.channels().insert(name, Imf::Channel(half ? Imf::HALF : Imf::FLOAT));
            if (half)
                fb.insert(name, Imf::Slice(Imf::HALF, reinterpret_cast<char*>(halves.data() + half_of[c]), hxs, hys));
            else
                fb.insert(name, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(const_cast<float*>(image.data.data()) + c), xs, ys));
        }
        Imf::OutputFile file(tmp.c_str(), header, threads);
        file.setFrameBuffer(fb);
        file.writePixels(image.height);
    } catch (const std::exception& e) {
        discard_temporary(tmp);
        throw IoError(file_message(path, std::string("could not write: ") + e.what()));
    }
    commit_temporary(tmp, path);
}

void write_png(const std::string& path, const Image& image, const float background[3])
{
    check_image(path, image);
    const int r = image.channel_index("R"), g = image.channel_index("G"), b = image.channel_index("B");
    if (r < 0 || g < 0 || b < 0)
        throw InputError(file_message(path, "a PNG preview needs channels R, G and B"));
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
    if (!in) throw IoError(file_message(path, "cannot read image: " + oiio_error<OIIO::ImageInput>(nullptr)));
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
        const std::string msg = oiio_error(in.get());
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
            if (int(c) == alpha || is_alpha_name(image.channels[c]) || is_depth_channel(image.channels[c]))
                continue;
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
        if (from_alpha)
            v = p[alpha];
        else if (r >= 0 && g >= 0 && b >= 0)
            v = 0.2126f * p[r] + 0.7152f * p[g] + 0.0722f * p[b];
        else
            v = p[single];
        gobo.data[i] = std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f;
    }
    return gobo;
}

} // namespace cumulo::io
