/// @file deep_exr.cpp
/// @brief Deep scanline OpenEXR output through OpenEXR itself: OIIO cannot
///        set the deepImageState header attribute that tells readers (Nuke,
///        OIIO) the samples are already tidy.
#include "cumulo/io/deep.h"
#include "cumulo/io/atomic_file.h"
#include "cumulo/error.h"
#include "exr_header.h"

#include <Imath/half.h>
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfDeepFrameBuffer.h>
#include <OpenEXR/ImfDeepImageStateAttribute.h>
#include <OpenEXR/ImfDeepScanLineOutputFile.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfPartType.h>
#include <OpenEXR/ImfStandardAttributes.h>

#include <atomic>
#include <filesystem>
#include <unistd.h>

namespace fs = std::filesystem;

namespace cumulo::io {

void write_deep_exr(const std::string& path, const DeepImage& img, const DeepExrOptions& opt)
{
    static const char* required[] = {"R", "G", "B", "A", "Z", "ZBack"};
    if (img.channels.size() < 6)
        throw InputError(file_message(path, "a deep image needs channels R, G, B, A, Z, ZBack"));
    for (int i = 0; i < 6; ++i)
        if (img.channels[i] != required[i])
            throw InputError(file_message(path, "deep channels must start R, G, B, A, Z, ZBack"));
    const size_t npix = size_t(img.width) * img.height;
    if (img.width < 1 || img.height < 1 || img.count.size() != npix || img.offset.size() != npix)
        throw InputError(file_message(path, "deep image size does not match its sample tables"));
    const fs::path tmp = temporary_for(path);
    const int nc = img.channel_count();
    auto is_depth = [](const std::string& n) { return n == "Z" || n == "ZBack"; };
    try {
        Imf::Header header(img.width, img.height);
        header.compression() = Imf::ZIPS_COMPRESSION;
        header.setType(Imf::DEEPSCANLINE);
        Imf::addDeepImageState(header, Imf::DIS_TIDY);
        detail::add_attributes(header, opt.attributes, opt.typed_attributes, path);
        for (const std::string& c : img.channels)
            header.channels().insert(c, Imf::Channel(is_depth(c) || !opt.half ? Imf::FLOAT : Imf::HALF));
        // Sample tables: per pixel, a pointer to its first sample of each
        // channel; samples of one channel are nc values apart.
        std::vector<unsigned int> counts(img.count.begin(), img.count.end());
        std::vector<Imath::half> halves;
        if (opt.half) {
            halves.resize(img.data.size());
            for (size_t i = 0; i < img.data.size(); ++i) halves[i] = Imath::half(img.data[i]);
        }
        std::vector<std::vector<char*>> ptrs(nc, std::vector<char*>(npix));
        for (int c = 0; c < nc; ++c) {
            const bool h = opt.half && !is_depth(img.channels[c]);
            for (size_t p = 0; p < npix; ++p) {
                // A pixel without samples has no pointer (OpenEXR reads
                // none; and an image without any has no data to point into:
                // an offset from its null data() is undefined).
                if (img.count[p] == 0) {
                    ptrs[c][p] = nullptr;
                    continue;
                }
                const size_t first = (size_t(img.offset[p]) * nc + c);
                ptrs[c][p] = h ? reinterpret_cast<char*>(halves.data() + first)
                               : reinterpret_cast<char*>(const_cast<float*>(img.data.data()) + first);
            }
        }
        Imf::DeepFrameBuffer fb;
        fb.insertSampleCountSlice(Imf::Slice(Imf::UINT, reinterpret_cast<char*>(counts.data()), sizeof(unsigned int),
                                             sizeof(unsigned int) * img.width));
        for (int c = 0; c < nc; ++c) {
            const bool h = opt.half && !is_depth(img.channels[c]);
            fb.insert(img.channels[c],
                      Imf::DeepSlice(h ? Imf::HALF : Imf::FLOAT, reinterpret_cast<char*>(ptrs[c].data()), sizeof(char*),
                                     sizeof(char*) * img.width, (h ? sizeof(Imath::half) : sizeof(float)) * nc));
        }
        {
            Imf::DeepScanLineOutputFile file(tmp.c_str(), header);
            file.setFrameBuffer(fb);
            file.writePixels(img.height);
        }
    } catch (const Error&) {
        discard_temporary(tmp);
        throw;
    } catch (const std::exception& e) {
        discard_temporary(tmp);
        throw IoError(file_message(path, std::string("could not write deep EXR: ") + e.what()));
    }
    commit_temporary(tmp, path);
}

} // namespace cumulo::io
