/// @file exr_attributes.cpp
/// @brief Typed OpenEXR header attributes: written into a header, read
///        from a file, chosen for compositing to carry (exr_attributes.h).
#include "cumulo/io/exr_attributes.h"
#include "cumulo/error.h"
#include "exr_header.h"

#include <Imath/ImathMatrix.h>
#include <Imath/ImathVec.h>
#include <OpenEXR/ImfAttribute.h>
#include <OpenEXR/ImfChromaticitiesAttribute.h>
#include <OpenEXR/ImfFloatAttribute.h>
#include <OpenEXR/ImfIntAttribute.h>
#include <OpenEXR/ImfMatrixAttribute.h>
#include <OpenEXR/ImfMultiPartInputFile.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <OpenEXR/ImfTestFile.h>
#include <OpenEXR/ImfVecAttribute.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>

namespace cumulo::io {

namespace {

template <class... F>
struct overloaded : F... {
    using F::operator()...;
};
template <class... F>
overloaded(F...) -> overloaded<F...>;

/// The attributes OpenEXR sets itself (the image's layout, not metadata).
bool is_structural(const std::string& name)
{
    static const std::set<std::string> names = {
        "channels",           "compression",       "dataWindow", "displayWindow", "lineOrder", "pixelAspectRatio",
        "screenWindowCenter", "screenWindowWidth", "tiles",      "name",          "type",      "version",
        "chunkCount",         "maxSamplesPerPixel"};
    return names.count(name) > 0;
}

/// @a a into @a header as its OpenEXR type (for worldToCamera and
/// worldToNDC what Imf::addWorldToCamera and Imf::addWorldToNDC do).
void insert(Imf::Header& header, const ExrAttribute& a)
{
    std::visit(overloaded{
                   [&](const std::string& v) { header.insert(a.name, Imf::StringAttribute(v)); },
                   [&](int v) { header.insert(a.name, Imf::IntAttribute(v)); },
                   [&](float v) { header.insert(a.name, Imf::FloatAttribute(v)); },
                   [&](const V2f& v) { header.insert(a.name, Imf::V2fAttribute(Imath::V2f(v[0], v[1]))); },
                   [&](const V3f& v) { header.insert(a.name, Imf::V3fAttribute(Imath::V3f(v[0], v[1], v[2]))); },
                   [&](const M44f& m) {
                       Imath::M44f x;
                       for (int r = 0; r < 4; ++r)
                           for (int c = 0; c < 4; ++c) x[r][c] = m[size_t(r)][size_t(c)];
                       header.insert(a.name, Imf::M44fAttribute(x));
                   },
                   [&](const Chromaticities& c) {
                       header.insert(a.name,
                                     Imf::ChromaticitiesAttribute(
                                         Imf::Chromaticities(Imath::V2f(c[0], c[1]), Imath::V2f(c[2], c[3]),
                                                             Imath::V2f(c[4], c[5]), Imath::V2f(c[6], c[7]))));
                   },
               },
               a.value);
}

/// The attribute @a a as an ExrValue, or false for a type ExrValue lacks.
bool value_of(const Imf::Attribute& a, ExrValue& out)
{
    if (auto s = dynamic_cast<const Imf::StringAttribute*>(&a)) out = s->value();
    else if (auto i = dynamic_cast<const Imf::IntAttribute*>(&a)) out = i->value();
    else if (auto f = dynamic_cast<const Imf::FloatAttribute*>(&a)) out = f->value();
    else if (auto v2 = dynamic_cast<const Imf::V2fAttribute*>(&a)) out = V2f{v2->value().x, v2->value().y};
    else if (auto v3 = dynamic_cast<const Imf::V3fAttribute*>(&a))
        out = V3f{v3->value().x, v3->value().y, v3->value().z};
    else if (auto m = dynamic_cast<const Imf::M44fAttribute*>(&a)) {
        M44f x;
        for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) x[size_t(r)][size_t(c)] = m->value()[r][c];
        out = x;
    } else if (auto ch = dynamic_cast<const Imf::ChromaticitiesAttribute*>(&a)) {
        const Imf::Chromaticities& c = ch->value();
        out = Chromaticities{c.red.x, c.red.y, c.green.x, c.green.y, c.blue.x, c.blue.y, c.white.x, c.white.y};
    } else return false;
    return true;
}

} // namespace

namespace detail {

void add_attributes(Imf::Header& header, const std::vector<std::pair<std::string, std::string>>& strings,
                    const std::vector<ExrAttribute>& typed, const std::string& path)
{
    std::set<std::string> seen;
    auto check = [&](const std::string& name) {
        if (name.empty()) throw InputError(file_message(path, "an EXR attribute without a name"));
        if (is_structural(name))
            throw InputError(file_message(path, "EXR attribute '" + name + "' is set by OpenEXR itself"));
        if (!seen.insert(name).second)
            throw InputError(file_message(path, "EXR attribute '" + name + "' is given twice"));
    };
    for (const auto& [name, value] : strings) {
        check(name);
        header.insert(name, Imf::StringAttribute(value));
    }
    for (const ExrAttribute& a : typed) {
        check(a.name);
        insert(header, a);
    }
}

} // namespace detail

namespace {

std::uint32_t le32(const unsigned char* b)
{
    return std::uint32_t(b[0]) | std::uint32_t(b[1]) << 8 | std::uint32_t(b[2]) << 16 | std::uint32_t(b[3]) << 24;
}

/// The bytes OpenEXR 3.1 reads for a value of the attribute type @a type
/// whatever its size field says (each type's readValueFrom), or -1 for the
/// types it reads by their size field or parses (chlist, preview).
int fixed_value_size(const std::string& type)
{
    static const std::pair<const char*, int> sizes[] = {
        {"box2i", 16},
        {"box2f", 16},
        {"chromaticities", 32},
        {"compression", 1},
        {"deepImageState", 1},
        {"double", 8},
        {"envmap", 1},
        {"float", 4},
        {"int", 4},
        {"keycode", 28},
        {"lineOrder", 1},
        {"m33f", 36},
        {"m33d", 72},
        {"m44f", 64},
        {"m44d", 128},
        {"rational", 8},
        {"tiledesc", 9},
        {"timecode", 8},
        {"v2i", 8},
        {"v2f", 8},
        {"v2d", 16},
        {"v3i", 12},
        {"v3f", 12},
        {"v3d", 24},
    };
    for (const auto& [name, bytes] : sizes)
        if (type == name) return bytes;
    return -1;
}

/// Walks a channel list as OpenEXR reads it (ImfChannelListAttribute.cpp):
/// names of at most 255 characters, each followed by 16 bytes (type,
/// pLinear, 3 reserved, x and y sampling), up to an empty name. Advances
/// @a pos past it; never reads more than @a size + 1 bytes.
template <class Fail>
void check_channel_list(std::ifstream& in, std::uint64_t& pos, std::uint64_t size, const Fail& fail)
{
    const std::uint64_t end = pos + size;
    for (;;) {
        size_t length = 0;
        for (;;) {
            if (pos >= end) fail("a channel list that runs past its size");
            const int c = in.get();
            if (c == std::char_traits<char>::eof()) fail("the file ends inside the channel list");
            ++pos;
            if (c == 0) break;
            if (++length > 255) fail("a channel name longer than 255 characters");
        }
        if (length == 0) return;  // the empty name that ends the list
        if (end - pos < 16) fail("a channel list that runs past its size");
        in.seekg(16, std::ios::cur);
        pos += 16;
    }
}

} // namespace

void check_exr_structure(const std::string& path)
{
    std::ifstream in(path, std::ios::binary);
    if (!in) return;  // the reader that follows names the missing file
    std::error_code ec;
    const std::uint64_t file_size = std::filesystem::file_size(path, ec);
    if (ec) return;
    unsigned char head[8];
    if (!in.read(reinterpret_cast<char*>(head), 8)) return;
    if (!(head[0] == 0x76 && head[1] == 0x2f && head[2] == 0x31 && head[3] == 0x01)) return;
    // The version field (little-endian int32): the version in its low byte,
    // flags above it.
    const std::uint32_t version = le32(head + 4);
    const bool multipart = version & 0x1000;              // bit 12
    const size_t max_name = (version & 0x400) ? 255 : 31;  // bit 10: long names
    std::uint64_t pos = 8;
    auto fail = [&](const std::string& what) {
        throw IoError(file_message(path, "EXR header, byte " + std::to_string(pos) + ": " + what));
    };
    // A NUL-terminated name of at most max_name characters; "" ends a header.
    auto read_name = [&](const char* what) {
        std::string s;
        for (;;) {
            const int c = in.get();
            if (c == std::char_traits<char>::eof()) fail(std::string("the file ends inside an attribute ") + what);
            ++pos;
            if (c == 0) return s;
            if (s.size() == max_name)
                fail(std::string("an attribute ") + what + " longer than " + std::to_string(max_name) + " characters");
            s.push_back(char(c));
        }
    };
    constexpr int max_attributes = 100000;  // far beyond any real header
    for (int part = 0;; ++part) {
        int count = 0;
        for (;; ++count) {
            const std::string name = read_name("name");
            if (name.empty()) break;
            if (count == max_attributes) fail("more than " + std::to_string(max_attributes) + " attributes");
            const std::string type = read_name("type");
            unsigned char b[4];
            if (!in.read(reinterpret_cast<char*>(b), 4)) fail("the file ends inside attribute '" + name + "'");
            pos += 4;
            const std::int32_t size = std::int32_t(le32(b));
            if (size < 0 || std::uint64_t(size) > file_size - pos)
                fail("attribute '" + name + "' (" + type + ") claims " + std::to_string(size) + " bytes, " +
                     std::to_string(file_size - pos) + " are left in the file");
            // Walk the value as OpenEXR will read it: it trusts the size
            // field only for strings, vectors and opaque types. A channel
            // list is read up to its empty name and a fixed-size type for
            // its own size, wherever the size field says the value ends
            // (ImfHeader.cpp, Header::readFrom). A size that disagrees would
            // send OpenEXR's reading on from another byte than this walk,
            // into bytes never checked: a 1 KB file whose chlist claimed
            // 113 bytes of 18 led OpenEXR to a 2 GiB string (fuzz_deep_exr).
            const int fixed = fixed_value_size(type);
            if (fixed >= 0 && size != fixed)
                fail("attribute '" + name + "' (" + type + ") claims " + std::to_string(size) +
                     " bytes, its type has " + std::to_string(fixed));
            if (type == "chlist") {
                const std::uint64_t start = pos;
                check_channel_list(in, pos, std::uint64_t(size), fail);
                if (pos - start != std::uint64_t(size))
                    fail("attribute '" + name + "' (chlist) claims " + std::to_string(size) +
                         " bytes, its channel list has " + std::to_string(pos - start));
                continue;
            }
            if (name == "chunkCount" && type == "int") {
                // Each chunk has an 8-byte offset in the table after the
                // headers: OpenEXR sizes that table by this count (a
                // negative one made it resize a vector to 2^64 - 2^31 and
                // throw std::length_error; fuzz_deep_exr).
                unsigned char v[4];
                if (!in.read(reinterpret_cast<char*>(v), 4)) fail("the file ends inside attribute 'chunkCount'");
                const std::int32_t chunks = std::int32_t(le32(v));
                if (chunks < 0 || 8 * std::uint64_t(chunks) > file_size)
                    fail("attribute 'chunkCount' claims " + std::to_string(chunks) + " chunks, whose offsets alone " +
                         "are more than a " + std::to_string(file_size) + "-byte file can hold");
                pos += 4;
                continue;
            }
            if (type == "floatvector" && size % 4 != 0)
                fail("attribute '" + name + "' (floatvector) claims " + std::to_string(size) +
                     " bytes, not a whole number of floats");
            if (type == "preview") {
                // width and height (uint32), then 4 bytes per pixel.
                unsigned char wh[8];
                if (size < 8 || !in.read(reinterpret_cast<char*>(wh), 8))
                    fail("attribute '" + name + "' (preview) is shorter than its width and height");
                // OpenEXR reads both as int; below 2^31, 4 w h cannot wrap.
                const std::uint64_t w = le32(wh), h = le32(wh + 4);
                if (w > 0x7fffffffu || h > 0x7fffffffu || 8 + 4 * w * h != std::uint64_t(size))
                    fail("attribute '" + name + "' (preview) is " + std::to_string(w) + "x" + std::to_string(h) +
                         " pixels in " + std::to_string(size) + " bytes");
                in.seekg(std::streamoff(size - 8), std::ios::cur);
                pos += std::uint64_t(size);
                continue;
            }
            in.seekg(std::streamoff(size), std::ios::cur);
            pos += std::uint64_t(size);
        }
        // Single-part: one header. Multi-part: headers until an empty one.
        if (!multipart || (count == 0 && part > 0)) break;
        if (count == 0) fail("a multi-part file whose first header is empty");
        if (in.peek() == 0) break;  // the empty header that ends the list
    }
}

std::vector<ExrAttribute> read_exr_attributes(const std::string& path)
{
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) throw IoError(file_message(path, "no such file"));
    if (!Imf::isOpenExrFile(path.c_str())) return {};
    check_exr_structure(path);
    std::vector<ExrAttribute> out;
    try {
        // Opening reads the headers (and the offset tables), no pixels.
        Imf::MultiPartInputFile file(path.c_str());
        const Imf::Header& header = file.header(0);
        for (auto it = header.begin(); it != header.end(); ++it) {
            ExrAttribute a{it.name(), {}};
            if (!is_structural(a.name) && value_of(it.attribute(), a.value)) out.push_back(std::move(a));
        }
    } catch (const std::exception& e) {
        throw IoError(file_message(path, std::string("cannot read the EXR header: ") + e.what()));
    }
    return out;
}

std::vector<ExrAttribute> carried_attributes(const std::vector<ExrAttribute>& attributes)
{
    // The camera: every image made from the pixels of one it saw was seen
    // by it too (Nuke's merges likewise pass one input's metadata); and its
    // pixels are still numbers in the same colour space.
    static const std::string names[] = {"worldToCamera", "worldToNDC", "chromaticities", "cumulo/working_space"};
    static const std::string prefixes[] = {"cumulo/camera/"};
    auto carried = [](const std::string& name) {
        return std::find(std::begin(names), std::end(names), name) != std::end(names) ||
            std::any_of(std::begin(prefixes), std::end(prefixes),
                        [&](const std::string& p) { return name.rfind(p, 0) == 0; });
    };
    std::vector<ExrAttribute> out;
    std::copy_if(attributes.begin(), attributes.end(), std::back_inserter(out),
                 [&](const ExrAttribute& a) { return carried(a.name); });
    return out;
}

} // namespace cumulo::io
