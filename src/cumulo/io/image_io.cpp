/// @file image_io.cpp
/// @brief Image files through OpenImageIO: 8-bit PNG previews through an
///        OpenColorIO view, any image read as float (its colours converted to
///        the working space), and gobos. Kept apart from image.cpp so that
///        cumulo._core does not link OIIO (and its ~260 libraries, 0.2 s to
///        load): a render that writes only EXRs never loads it.
#include "cumulo/io/image_io.h"
#include "cumulo/io/atomic_file.h"
#include "cumulo/io/exr_attributes.h"
#include "cumulo/memory.h"
#include "cumulo/error.h"
#include "oiio_message.h"
#include "open_image.h"
#include "pixels.h"

#include <OpenEXR/Iex.h>
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfCompression.h>
#include <OpenEXR/ImfDeepFrameBuffer.h>
#include <OpenEXR/ImfDeepScanLineInputPart.h>
#include <OpenEXR/ImfDeepTiledInputPart.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfMultiPartInputFile.h>
#include <OpenEXR/ImfPartType.h>
#include <OpenEXR/ImfTestFile.h>
#include <OpenImageIO/imageio.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <cstring>
#include <memory>

namespace fs = std::filesystem;
namespace OIIO = OIIO_NAMESPACE;

namespace cumulo::io {

using detail::check_image;
using detail::is_alpha_name;
using detail::is_depth_channel;
using detail::oiio_message;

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
    // OIIO's PNG writer reports success on a full disk (libpng's write errors
    // do not reach it) and leaves an empty or cut file: read the file back,
    // every pixel, before it takes the name.
    if (ok) {
        auto in = OIIO::ImageInput::create(plugin);
        OIIO::ImageSpec got;
        const bool opened = in && in->open(tmp.string(), got);
        std::vector<unsigned char> back(opened ? size_t(got.image_bytes()) : 0);
        ok = opened && got.width == spec.width && got.height == spec.height &&
            in->read_image(0, 0, 0, got.nchannels, got.format, back.data());
        if (!ok) {
            const std::string why = in ? oiio_message(in->geterror()) : oiio_message({});
            msg = "the file did not reach the disk whole (is it full?); reading it back: " + why;
        }
        if (opened) in->close();
    }
    if (!ok) {
        discard_temporary(tmp);
        throw IoError(file_message(path, "could not write: " + msg));
    }
    commit_temporary(tmp, path);
}

} // namespace

void write_png(const std::string& path, const Image& image, const float background[3], const Preview& preview)
{
    check_image(path, image);
    if (!preview.config) throw InputError(file_message(path, "a PNG preview needs a colour config"));
    const int r = image.channel_index("R"), g = image.channel_index("G"), b = image.channel_index("B");
    if (r < 0 || g < 0 || b < 0) throw InputError(file_message(path, "a PNG preview needs channels R, G and B"));
    const int a = image.channel_index("A");
    const int src[3] = {r, g, b};
    // Checked before any pixel is touched: an unknown view names the file.
    try {
        preview.config->display_view(preview.display, preview.view, "preview");
    } catch (const InputError& e) {
        throw InputError(file_message(path, e.what()));
    }

    const size_t npix = size_t(image.width) * size_t(image.height);
    const size_t nch = image.channels.size();
    std::vector<float> rgb(npix * 3);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, npix, 8192), [&](const tbb::blocked_range<size_t>& range) {
        for (size_t i = range.begin(); i != range.end(); ++i) {
            const float* p = &image.data[i * nch];
            float alpha = a >= 0 ? p[a] : 1.0f;
            if (!std::isfinite(alpha)) alpha = 1.0f;
            alpha = std::clamp(alpha, 0.0f, 1.0f);
            for (int c = 0; c < 3; ++c) {
                // Premultiplied "over": colour + (1 - alpha) * background.
                const float v = p[src[c]] + (1.0f - alpha) * background[c];
                rgb[i * 3 + size_t(c)] = std::isfinite(v) ? v : 0.0f;
            }
        }
    });
    preview.config->to_display(rgb.data(), npix, 3, preview.working_space, preview.display, preview.view);
    std::vector<uint8_t> pixels(npix * 3);
    for (size_t i = 0; i < npix * 3; ++i) {
        const float v = rgb[i];
        pixels[i] = uint8_t(std::lround((v > 0.0f ? std::min(v, 1.0f) : 0.0f) * 255.0f));  // NaN → 0
    }

    OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
    spec.channelnames = {"R", "G", "B"};
    spec.attribute("oiio:ColorSpace", "sRGB");
    write_atomically(path, "png", spec, OIIO::TypeDesc::UINT8, pixels.data());
}

namespace {

/// A file's pixels as stored, and what its header says about them.
struct RawImage {
    Image image;
    int alpha = -1;             ///< its alpha channel, or -1
    bool unassociated = false;  ///< colour not (yet) multiplied by alpha
    bool integer = false;       ///< 8- or 16-bit integer file
    std::string colorspace;     ///< oiio:ColorSpace, as the file or OIIO's reader says
};

/// Deflate's largest compression ratio: no deflated stream (a PNG's pixels,
/// a ZIP-compressed EXR chunk) holds more than this many bytes per byte, so
/// a header claiming more pixels than the file could hold is a lie.
constexpr double kDeflateMaxRatio = 1032.0;

/// Whether @a bytes of data are more than a file of @a file_size bytes can
/// hold compressed at most @a ratio : 1 (by default deflated), with 64 KB
/// for headers and tables.
bool more_than_file_holds(double bytes, double file_size, double ratio = kDeflateMaxRatio)
{
    return bytes > ratio * file_size + 65536.0;
}

/// The most a flat EXR part's pixels can be compressed, per compression
/// (bytes of pixel data per byte of file; 0: no bound known), each about
/// twice or more the largest ratio possible or seen: NONE stores them; RLE
/// packs a run of up to 128 equal bytes in 2 (a flat 4096² RGBA half image:
/// 61.8:1); ZIP(S) is deflate (1032 at most; 954 seen); PXR24 deflates
/// floats cut to 24 bits; PIZ's Huffman codes runs of equal values (402
/// seen); B44A packs a flat 4x4 block of halves (32 bytes) in 3 (10.7); DWA
/// run-length codes zero AC coefficients and deflates them (DWAB 13993
/// seen). A file claiming more is a lie (fuzz_gobo_exr: a 707-byte ZIP file
/// claiming 3997704x8 RGBA halves, 256 MB).
double exr_max_ratio(Imf::Compression c)
{
    switch (c) {
    case Imf::NO_COMPRESSION: return 1.0;
    case Imf::RLE_COMPRESSION: return 128.0;
    case Imf::ZIPS_COMPRESSION:
    case Imf::ZIP_COMPRESSION: return kDeflateMaxRatio;
    case Imf::PXR24_COMPRESSION: return kDeflateMaxRatio * 4.0 / 3.0;
    case Imf::PIZ_COMPRESSION: return 2048.0;
    case Imf::B44_COMPRESSION:
    case Imf::B44A_COMPRESSION: return 16.0;
    case Imf::DWAA_COMPRESSION:
    case Imf::DWAB_COMPRESSION: return 65536.0;
    default: return 0.0;
    }
}

/// A PNG's chunks (8-byte signature; then big-endian length, type, data,
/// CRC, up to IEND), each length checked against the bytes left before
/// libpng reads it: Debian's libpng allocates what a chunk claims (a
/// 367-byte file's tEXt chunk claimed 1.9 GB; found by fuzz_gobo_png).
void check_png_structure(const std::string& path)
{
    std::ifstream in(path, std::ios::binary);
    unsigned char sig[8];
    if (!in || !in.read(reinterpret_cast<char*>(sig), 8)) return;
    static const unsigned char png[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    if (std::memcmp(sig, png, 8) != 0) return;
    std::error_code ec;
    const std::uint64_t size = fs::file_size(path, ec);
    if (ec) return;
    std::uint64_t pos = 8;
    while (pos + 8 <= size) {
        unsigned char h[8];
        if (!in.read(reinterpret_cast<char*>(h), 8)) return;  // libpng reports the truncation
        const std::uint64_t length =
            std::uint64_t(h[0]) << 24 | std::uint64_t(h[1]) << 16 | std::uint64_t(h[2]) << 8 | std::uint64_t(h[3]);
        const std::string type(reinterpret_cast<const char*>(h + 4), 4);
        if (length + 4 > size - pos - 8)
            throw IoError(file_message(path,
                                       "PNG chunk '" + type + "' at byte " + std::to_string(pos) + " claims " +
                                           std::to_string(length) + " bytes, " + std::to_string(size - pos - 8) +
                                           " are left in the file"));
        if (type == "IEND") return;
        pos += 12 + length;
        in.seekg(std::streamoff(length + 4), std::ios::cur);
    }
}

/// The samples a deep part's count tables claim, read with OpenEXR: only
/// the tables (4 bytes a pixel of a data window its file can hold), not
/// the samples, which OIIO allocates for all at once before it reads them.
std::uint64_t deep_sample_total(Imf::MultiPartInputFile& in, int part, const Imf::Header& header)
{
    const Imath::Box2i& dw = header.dataWindow();
    const size_t w = size_t(std::int64_t(dw.max.x) - dw.min.x + 1), h = size_t(std::int64_t(dw.max.y) - dw.min.y + 1);
    std::vector<unsigned int> counts(w * h, 0);
    Imf::DeepFrameBuffer fb;
    fb.insertSampleCountSlice(Imf::Slice::Make(Imf::UINT, counts.data(), dw));
    if (header.type() == Imf::DEEPTILE) {
        Imf::DeepTiledInputPart tiles(in, part);
        tiles.setFrameBuffer(fb);
        tiles.readPixelSampleCounts(0, tiles.numXTiles(0) - 1, 0, tiles.numYTiles(0) - 1, 0, 0);
    } else {
        Imf::DeepScanLineInputPart lines(in, part);
        lines.setFrameBuffer(fb);
        lines.readPixelSampleCounts(dw.min.y, dw.max.y);
    }
    std::uint64_t total = 0;
    for (unsigned int c : counts) total += c;
    return total;
}

/// An EXR's headers checked with OpenEXR before OIIO opens it (see
/// check_image_file).
void check_exr_header(const std::string& path)
{
    if (!Imf::isOpenExrFile(path.c_str())) return;
    check_exr_structure(path);  // before OpenEXR allocates what the header claims
    try {
        Imf::MultiPartInputFile in(path.c_str());
        std::error_code ec;
        const std::uint64_t file_size = fs::file_size(path, ec);
        for (int part = 0; part < in.parts(); ++part) {
            const Imf::Header& header = in.header(part);
            // A deep part stores each chunk's sample-count table compressed, at
            // most kDeflateMaxRatio (ZIP; RLE and none pack less): a data
            // window whose counts the file could not hold is a lie, refused
            // before OIIO and OpenEXR allocate for it (fuzz_deep_exr: a 1 KB
            // file claiming 200 M pixels).
            const bool deep = !ec && header.hasType() && Imf::isDeepData(header.type());
            const Imath::Box2i& dw = header.dataWindow();
            const std::uint64_t w = std::uint64_t(std::int64_t(dw.max.x) - dw.min.x + 1);
            const std::uint64_t h = std::uint64_t(std::int64_t(dw.max.y) - dw.min.y + 1);
            // A window to bound, in a file of known size.
            const bool sized = !ec && dw.max.x >= dw.min.x && dw.max.y >= dw.min.y;
            if (deep && sized && more_than_file_holds(double(w) * double(h) * 4.0, double(file_size)))
                throw IoError(file_message(path,
                                           "deep data window " + std::to_string(w) + "x" + std::to_string(h) +
                                               " is more than a " + std::to_string(file_size) + "-byte file can hold"));
            const Imf::ChannelList& channels = header.channels();
            double sample_bytes = 0.0, pixel_data = 0.0;
            for (auto c = channels.begin(); c != channels.end(); ++c) {
                const int type = int(c.channel().type);
                if (type != Imf::UINT && type != Imf::HALF && type != Imf::FLOAT)
                    throw IoError(file_message(path,
                                               "part " + std::to_string(part) + ", channel '" + std::string(c.name()) +
                                                   "': unknown pixel type " + std::to_string(type) +
                                                   " (not uint, half or float)"));
                sample_bytes += type == Imf::HALF ? 2.0 : 4.0;
                const double xs = std::max(1, c.channel().xSampling), ys = std::max(1, c.channel().ySampling);
                pixel_data += std::ceil(double(w) / xs) * std::ceil(double(h) / ys) * (type == Imf::HALF ? 2.0 : 4.0);
            }
            const double ratio = exr_max_ratio(header.compression());
            if (!deep && sized && ratio > 0.0 && more_than_file_holds(pixel_data, double(file_size), ratio))
                throw IoError(file_message(path,
                                           "part " + std::to_string(part) + ": " + std::to_string(w) + "x" +
                                               std::to_string(h) + " pixels of " + std::to_string(int(sample_bytes)) +
                                               " bytes are more than a " + std::to_string(file_size) +
                                               "-byte file can hold"));
            // The samples are stored compressed too, at most kDeflateMaxRatio:
            // counts claiming more than the file could hold are a lie, refused
            // before OIIO allocates for them (a 488-byte file claiming 10^8
            // samples made it allocate 2 GB; found in review).
            if (deep) {
                std::uint64_t samples = 0;
                try {
                    samples = deep_sample_total(in, part, header);
                } catch (const Iex::BaseExc& e) {
                    // A cut or corrupt table: what reading the image would say.
                    throw IoError(file_message(path, std::string("unreadable or truncated deep image: ") + e.what()));
                }
                if (more_than_file_holds(double(samples) * sample_bytes, double(file_size)))
                    throw IoError(file_message(path,
                                               "part " + std::to_string(part) + ": " + std::to_string(samples) +
                                                   " deep samples of " + std::to_string(int(sample_bytes)) +
                                                   " bytes are more than a " + std::to_string(file_size) +
                                                   "-byte file can hold"));
            }
        }
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        // OpenEXR's own errors (Iex::BaseExc is a std::exception) and the
        // standard library's it lets out (std::length_error for a table it
        // sizes by a header field).
        throw IoError(file_message(path, std::string("not a readable EXR: ") + e.what()));
    }
}

} // namespace

void check_image_file(const std::string& path)
{
    check_exr_header(path);
    check_png_structure(path);
}

namespace detail {

std::unique_ptr<OIIO::ImageInput> open_image(const std::string& path, const OIIO::ImageSpec* config)
{
    // OIIO's names of the formats read: the ones artists' gobos and HDRIs
    // come in. Every other reader OIIO has (WebP, DDS, PSD, FITS, ICO...)
    // would be reachable by any file otherwise, unchecked and unfuzzed here.
    static const char* const kRead[][2] = {
        {"openexr", "OpenEXR"}, {"hdr", "Radiance HDR"}, {"png", "PNG"}, {"tiff", "TIFF"}, {"jpeg", "JPEG"}};
    std::error_code ec;
    if (!fs::exists(path, ec)) throw IoError(file_message(path, "no such file"));
    if (fs::is_directory(path, ec)) throw IoError(file_message(path, "is a directory, not an image"));
    check_image_file(path);
    // create() without opening picks the reader by the file's contents (the
    // named reader's valid_file first, then each other reader's).
    std::unique_ptr<OIIO::ImageInput> in = OIIO::ImageInput::create(path, /*do_open=*/false);
    if (!in) throw IoError(file_message(path, "cannot read image: " + oiio_message({})));
    const std::string format = in->format_name();
    const auto known = std::find_if(std::begin(kRead), std::end(kRead), [&](const auto& f) { return format == f[0]; });
    if (known == std::end(kRead))
        throw IoError(
            file_message(path, "is a " + format + " image; cumulo reads OpenEXR, Radiance HDR, PNG, TIFF and JPEG"));
    std::string ext = fs::path(path).extension().string();
    if (!ext.empty()) ext.erase(0, 1);
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char ch) { return char(std::tolower(ch)); });
    for (const auto& [name, extensions] : OIIO::get_extension_map()) {
        const bool names_it = std::find(extensions.begin(), extensions.end(), ext) != extensions.end();
        if (names_it && name != format)
            throw IoError(file_message(path,
                                       "is named ." + ext + " but holds " + std::string((*known)[1]) +
                                           " data; give it the extension of what it is"));
    }
    OIIO::ImageSpec spec;
    const bool opened = config ? in->open(path, spec, *config) : in->open(path, spec);
    if (!opened) throw IoError(file_message(path, "cannot read image: " + oiio_message(in->geterror())));
    return in;
}

bool read_as_float(OIIO::ImageInput& in, float* out)
{
    // The file's own pixel layout first, converted here channel by channel:
    // OIIO 2.4's converting read_scanlines allocates at least 256 scanlines
    // whatever the image's height (819 MB for a 400000x8 RGBA half EXR of
    // 25 KB); reading natively allocates nothing of its own.
    const OIIO::ImageSpec& spec = in.spec();
    const size_t native_pixel = spec.pixel_bytes(/*native=*/true);
    std::vector<unsigned char> native(size_t(spec.width) * size_t(spec.height) * native_pixel);
    if (!in.read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::UNKNOWN, native.data())) return false;
    const OIIO::stride_t from_pixel = OIIO::stride_t(native_pixel);
    const OIIO::stride_t to_pixel = OIIO::stride_t(spec.nchannels) * OIIO::stride_t(sizeof(float));
    size_t offset = 0;
    for (int c = 0; c < spec.nchannels; ++c) {
        const OIIO::TypeDesc from = spec.channelformat(c);
        if (!OIIO::convert_image(1, spec.width, spec.height, 1, native.data() + offset, from, from_pixel,
                                 from_pixel * spec.width, OIIO::AutoStride, out + c, OIIO::TypeDesc::FLOAT, to_pixel,
                                 to_pixel * spec.width, OIIO::AutoStride))
            return false;
        offset += from.size();
    }
    return true;
}

} // namespace detail

namespace {

RawImage read_raw(const std::string& path)
{
    // Keep unassociated alpha as the file has it (PNG, some TIFFs): OIIO would
    // otherwise premultiply the encoded values, before their decoding. The
    // colour is converted first and premultiplied after.
    OIIO::ImageSpec config;
    config.attribute("oiio:UnassociatedAlpha", 1);
    auto in = detail::open_image(path, &config);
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
    // Before the float image is allocated: a PNG's pixels are deflated (at
    // most kDeflateMaxRatio), so a size its file could not hold is a lie (fuzz_gobo_png:
    // a 200-byte file claiming gigapixels); then the floats must fit in memory.
    const double pixels = double(spec.width) * double(spec.height);
    std::error_code size_ec;
    const double file_size = double(fs::file_size(path, size_ec));
    if (!size_ec && std::string(in->format_name()) == "png" &&
        more_than_file_holds(pixels * double(spec.nchannels) * double(spec.format.size()), file_size)) {
        in->close();
        throw IoError(file_message(path,
                                   "a " + std::to_string(spec.width) + "x" + std::to_string(spec.height) +
                                       " PNG is more than a " + std::to_string(std::uint64_t(file_size)) +
                                       "-byte file can hold"));
    }
    try {
        check_memory(
            pixels * (double(spec.nchannels) * 4.0 + double(spec.pixel_bytes(true))),
            file_message(path, "reading " + std::to_string(spec.width) + "x" + std::to_string(spec.height) + " pixels"),
            "is the image's size right?");
    } catch (...) {
        in->close();
        throw;
    }

    std::vector<std::string> names = spec.channelnames;
    names.resize(size_t(spec.nchannels));
    for (int c = 0; c < spec.nchannels; ++c)
        if (names[size_t(c)].empty()) names[size_t(c)] = "channel" + std::to_string(c);
    RawImage raw;
    raw.image = Image(spec.width, spec.height, names);
    // A truncated file makes the read return false.
    if (!detail::read_as_float(*in, raw.image.data.data())) {
        const std::string msg = oiio_message(in->geterror());
        in->close();
        throw IoError(file_message(path, "unreadable or truncated image: " + msg));
    }
    raw.alpha = spec.alpha_channel;
    if (raw.alpha < 0 || raw.alpha >= spec.nchannels) raw.alpha = raw.image.channel_index("A");
    raw.unassociated = spec.get_int_attribute("oiio:UnassociatedAlpha", 0) != 0;
    const OIIO::TypeDesc::BASETYPE base = OIIO::TypeDesc::BASETYPE(spec.format.basetype);
    raw.integer = base == OIIO::TypeDesc::UINT8 || base == OIIO::TypeDesc::UINT16 || base == OIIO::TypeDesc::INT8 ||
        base == OIIO::TypeDesc::INT16;
    raw.colorspace = spec.get_string_attribute("oiio:ColorSpace");
    in->close();
    return raw;
}

/// Multiplies colour by alpha where the file stored it unassociated.
void premultiply(RawImage& raw)
{
    if (!raw.unassociated || raw.alpha < 0) return;
    Image& image = raw.image;
    const size_t npix = size_t(image.width) * size_t(image.height);
    const size_t nch = image.channels.size();
    for (size_t i = 0; i < npix; ++i) {
        float* p = &image.data[i * nch];
        for (size_t c = 0; c < nch; ++c) {
            if (int(c) == raw.alpha || is_alpha_name(image.channels[c]) || is_depth_channel(image.channels[c]))
                continue;
            p[c] *= p[raw.alpha];
        }
    }
    raw.unassociated = false;
}

std::string lower(std::string s)
{
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char ch) { return char(std::tolower(ch)); });
    return s;
}

/// The space a file's colours are in (ColorIn's rule), canonical.
std::string file_space(const std::string& path, const RawImage& raw, const ColorIn& colors)
{
    const ColorConfig& cfg = *colors.config;
    if (!colors.file_space.empty()) {
        try {
            return cfg.space(colors.file_space, "colorspace");
        } catch (const InputError& e) {
            throw InputError(file_message(path, e.what()));
        }
    }
    // OIIO says "linear" of any float file it knows nothing about: that is
    // "scene-linear", i.e. the working space, not one primaries' linear.
    const std::string tag = lower(raw.colorspace);
    if (!tag.empty() && tag != "linear") {
        const std::string s = cfg.find_space(raw.colorspace);
        if (!s.empty()) return s;
    }
    if (raw.integer && tag != "linear") {
        for (const char* name : {"sRGB - Texture", "srgb_tx", "srgb_texture", "srgb_tex", "sRGB"}) {
            const std::string s = cfg.find_space(name);
            if (!s.empty()) return s;
        }
        const std::string s = cfg.role("texture_paint");
        if (!s.empty()) return cfg.space(s, "texture_paint role");
        throw InputError(file_message(path,
                                      "an 8/16-bit image, but the OpenColorIO config has no sRGB texture "
                                      "space to read it from; give its colorspace"));
    }
    return cfg.space(colors.working_space, "working_space");
}

/// The colour channels of a file with no R,G,B (grey, grey+alpha).
std::vector<size_t> grey_channels(const RawImage& raw)
{
    std::vector<size_t> out;
    const Image& image = raw.image;
    for (size_t c = 0; c < image.channels.size(); ++c)
        if (int(c) != raw.alpha && !is_alpha_name(image.channels[c]) && !is_depth_channel(image.channels[c]))
            out.push_back(c);
    return out;
}

void to_working(const std::string& path, RawImage& raw, const ColorIn& colors)
{
    if (!colors.config) throw InputError(file_message(path, "reading colours needs a colour config"));
    const ColorConfig& cfg = *colors.config;
    const std::string from = file_space(path, raw, colors);
    const std::string to = cfg.space(colors.working_space, "working_space");
    Image& image = raw.image;
    const bool has_rgb =
        image.channel_index("R") >= 0 && image.channel_index("G") >= 0 && image.channel_index("B") >= 0;
    // Unassociated colour converts as it is; associated colour is divided by
    // alpha first (a non-linear encoding of premultiplied values is not
    // premultiplied after decoding).
    if (has_rgb) {
        cfg.convert(image, from, to, /*unpremultiply_by=*/raw.unassociated ? -1 : raw.alpha);
    } else if (from != to) {
        // Grey: convert (v, v, v) and keep its luminance in the working space.
        const std::array<float, 3> w = cfg.luma(to);
        const size_t npix = size_t(image.width) * size_t(image.height), nch = image.channels.size();
        std::vector<float> rgb(npix * 3);
        for (size_t c : grey_channels(raw)) {
            for (size_t i = 0; i < npix; ++i) {
                const float* p = &image.data[i * nch];
                const float alpha = raw.alpha >= 0 && !raw.unassociated && p[raw.alpha] > 0.0f ? p[raw.alpha] : 1.0f;
                rgb[i * 3] = rgb[i * 3 + 1] = rgb[i * 3 + 2] = p[c] / alpha;
            }
            cfg.convert(rgb.data(), npix, 3, from, to);
            for (size_t i = 0; i < npix; ++i) {
                float* p = &image.data[i * nch];
                const float alpha = raw.alpha >= 0 && !raw.unassociated && p[raw.alpha] > 0.0f ? p[raw.alpha] : 1.0f;
                p[c] = alpha * (w[0] * rgb[i * 3] + w[1] * rgb[i * 3 + 1] + w[2] * rgb[i * 3 + 2]);
            }
        }
    }
}

} // namespace

Image read_image(const std::string& path)
{
    RawImage raw = read_raw(path);
    premultiply(raw);
    return std::move(raw.image);
}

Image read_image(const std::string& path, const ColorIn& colors)
{
    RawImage raw = read_raw(path);
    to_working(path, raw, colors);
    premultiply(raw);
    return std::move(raw.image);
}

std::string read_attribute(const std::string& path, const std::string& name)
{
    auto in = detail::open_image(path);
    const OIIO::ParamValue* p = in->spec().find_attribute(name);
    std::string value = p ? p->get_string(1 << 20) : std::string();
    in->close();
    return value;
}

Gobo read_gobo(const std::string& path, bool use_alpha, const ColorIn& colors)
{
    const Image image = read_image(path, colors);
    const std::array<float, 3> luma = colors.config->luma(colors.working_space);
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
        else if (r >= 0 && g >= 0 && b >= 0) v = luma[0] * p[r] + luma[1] * p[g] + luma[2] * p[b];
        else v = p[single];
        gobo.data[i] = std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f;
    }
    return gobo;
}

} // namespace cumulo::io
