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
    const std::uint32_t version = std::uint32_t(head[4]) | std::uint32_t(head[5]) << 8 | std::uint32_t(head[6]) << 16 |
        std::uint32_t(head[7]) << 24;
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
            const std::int32_t size = std::int32_t(std::uint32_t(b[0]) | std::uint32_t(b[1]) << 8 |
                                                   std::uint32_t(b[2]) << 16 | std::uint32_t(b[3]) << 24);
            if (size < 0 || std::uint64_t(size) > file_size - pos)
                fail("attribute '" + name + "' (" + type + ") claims " + std::to_string(size) + " bytes, " +
                     std::to_string(file_size - pos) + " are left in the file");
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
