/// @file image.cpp
/// @brief Float images in memory and multi-channel EXR files written through
///        OpenEXR itself (OpenImageIO is not linked here: see image_io.cpp).
#include "cumulo/io/image.h"
#include "cumulo/io/atomic_file.h"
#include "cumulo/error.h"
#include "cumulo/threads.h"
#include "exr_header.h"
#include "pixels.h"

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfThreading.h>
#include <Imath/half.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <filesystem>
#include <memory>
#include <set>

namespace fs = std::filesystem;

namespace cumulo::io {

Image::Image(int w, int h, std::vector<std::string> names, bool zero) : width(w), height(h), channels(std::move(names))
{
    if (w < 0 || h < 0)
        throw InputError("image size must not be negative (" + std::to_string(w) + " x " + std::to_string(h) + ")");
    const size_t n = size_t(w) * size_t(h) * channels.size();
    if (zero) data.assign(n, 0.0f);
    else data.resize(n);
}

int Image::channel_index(const std::string& name) const
{
    for (size_t i = 0; i < channels.size(); ++i)
        if (channels[i] == name) return int(i);
    return -1;
}

namespace detail {

void check_image(const std::string& path, const Image& image)
{
    if (image.width <= 0 || image.height <= 0)
        throw InputError(file_message(path,
                                      "cannot write an empty image (" + std::to_string(image.width) + " x " +
                                          std::to_string(image.height) + ")"));
    if (image.channels.empty()) throw InputError(file_message(path, "cannot write an image without channels"));
    const size_t expected = size_t(image.width) * size_t(image.height) * image.channels.size();
    if (image.data.size() != expected)
        throw InputError(file_message(path,
                                      "image data has " + std::to_string(image.data.size()) + " values, " +
                                          std::to_string(image.width) + " x " + std::to_string(image.height) + " x " +
                                          std::to_string(image.channels.size()) + " = " + std::to_string(expected) +
                                          " expected"));
}

} // namespace detail

void write_exr(const std::string& path, const Image& image, const ExrOptions& options)
{
    detail::check_image(path, image);
    std::set<std::string> seen;
    for (const std::string& name : image.channels) {
        if (name.empty()) throw InputError(file_message(path, "empty channel name"));
        if (!seen.insert(name).second) throw InputError(file_message(path, "channel '" + name + "' appears twice"));
    }
    static const std::pair<const char*, Imf::Compression> kinds[] = {
        {"none", Imf::NO_COMPRESSION},  {"rle", Imf::RLE_COMPRESSION},   {"zips", Imf::ZIPS_COMPRESSION},
        {"zip", Imf::ZIP_COMPRESSION},  {"piz", Imf::PIZ_COMPRESSION},   {"pxr24", Imf::PXR24_COMPRESSION},
        {"b44", Imf::B44_COMPRESSION},  {"b44a", Imf::B44A_COMPRESSION}, {"dwaa", Imf::DWAA_COMPRESSION},
        {"dwab", Imf::DWAB_COMPRESSION}};
    Imf::Compression compression = Imf::NUM_COMPRESSION_METHODS;
    std::string known;
    for (const auto& [name, c] : kinds) {
        if (options.compression == name) compression = c;
        known += std::string(known.empty() ? "" : ", ") + name;
    }
    if (compression == Imf::NUM_COMPRESSION_METHODS)
        throw InputError(
            file_message(path, "unknown EXR compression '" + options.compression + "' (one of " + known + ")"));

    // Written through OpenEXR itself: OIIO's writer converted and
    // interleaved the channels on one thread (about 1 s for an HD frame of
    // 32 channels); OpenEXR converts float to half and compresses its
    // blocks of scanlines on its own thread pool (the output bytes do not
    // depend on the thread count). No wall-clock attribute is written, so
    // identical renders give identical files.
    // As many as TBB may use (`--threads 1`: one worker; the calling thread
    // only hands finished blocks to the file).
    const int threads = allowed_threads();
    if (Imf::globalThreadCount() != threads) Imf::setGlobalThreadCount(threads);
    const fs::path tmp = temporary_for(path);
    const size_t nch = image.channels.size();
    try {
        Imf::Header header(image.width, image.height);
        header.compression() = compression;
        if (options.zip_level < 0 || options.zip_level > 9)
            throw InputError(file_message(path, "EXR zip_level must be 1..9 (0: OpenEXR's default)"));
        if (options.zip_level > 0) header.zipCompressionLevel() = options.zip_level;
        detail::add_attributes(header, options.attributes, options.typed_attributes, path);
        // OpenEXR writes a slice only in the file's own pixel type: the half
        // channels are converted here (in parallel), interleaved as given.
        std::vector<size_t> half_of(nch, size_t(-1));
        size_t nh = 0;
        for (size_t c = 0; c < nch; ++c)
            if (options.half && !detail::is_depth_channel(image.channels[c])) half_of[c] = nh++;
        const size_t npix = size_t(image.width) * size_t(image.height);
        // Not value-initialised (a 128 MiB memset on one thread for an HD
        // frame of 32 channels): the parallel loop below touches it first.
        std::unique_ptr<Imath::half[]> halves(new Imath::half[npix * nh]);
        if (nh > 0)
            tbb::parallel_for(tbb::blocked_range<size_t>(0, npix, 4096), [&](const tbb::blocked_range<size_t>& r) {
                for (size_t i = r.begin(); i != r.end(); ++i)
                    for (size_t c = 0; c < nch; ++c)
                        if (half_of[c] != size_t(-1))
                            halves[i * nh + half_of[c]] = Imath::half(image.data[i * nch + c]);
            });
        Imf::FrameBuffer fb;
        const size_t xs = sizeof(float) * nch, ys = xs * size_t(image.width);
        const size_t hxs = sizeof(Imath::half) * nh, hys = hxs * size_t(image.width);
        for (size_t c = 0; c < nch; ++c) {
            const std::string& name = image.channels[c];
            const bool half = half_of[c] != size_t(-1);
            header.channels().insert(name, Imf::Channel(half ? Imf::HALF : Imf::FLOAT));
            if (half)
                fb.insert(name, Imf::Slice(Imf::HALF, reinterpret_cast<char*>(halves.get() + half_of[c]), hxs, hys));
            else
                fb.insert(
                    name,
                    Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(const_cast<float*>(image.data.data()) + c), xs, ys));
        }
        Imf::OutputFile file(tmp.c_str(), header, threads);
        file.setFrameBuffer(fb);
        file.writePixels(image.height);
    } catch (const Error&) {
        discard_temporary(tmp);
        throw;
    } catch (const std::exception& e) {
        discard_temporary(tmp);
        throw IoError(file_message(path, std::string("could not write: ") + e.what()));
    }
    commit_temporary(tmp, path);
}

} // namespace cumulo::io
