/// @file mesh_io.cpp
/// @brief read_mesh: OBJ, PLY (ascii, binary little/big endian) and OFF readers;
///        read_ply_vertices: a PLY file's vertex columns (points files).
///
/// Proxy meshes can be large scans (a million vertices and more), so every
/// reader works on the whole file loaded into memory and parses numbers with
/// std::from_chars: no iostream per token, and no dependence on the C locale
/// (a host application may have set a locale with ',' as decimal point).

#include "cumulo/model/mesh.h"

#include "cumulo/error.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace cumulo::model {
namespace {

// ---- shared helpers -----------------------------------------------------------

/// A token quoted for an error message: bounded and printable, so that a
/// binary or garbage file still gives a one-line message.
std::string quote(std::string_view token)
{
    constexpr size_t max_len = 32;
    std::string out = "'";
    for (size_t i = 0; i < token.size() && i < max_len; ++i) {
        const unsigned char c = static_cast<unsigned char>(token[i]);
        out += std::isprint(c) ? static_cast<char>(c) : '?';
    }
    if (token.size() > max_len) out += "...";
    out += "'";
    return out;
}

std::string line_prefix(size_t line) { return "line " + std::to_string(line) + ": "; }

[[noreturn]] void parse_error(const std::string& path, const std::string& msg)
{
    throw ParseError(file_message(path, msg));
}

[[noreturn]] void input_error(const std::string& path, const std::string& msg)
{
    throw InputError(file_message(path, msg));
}

std::string read_file(const std::string& path)
{
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (!fs::exists(st)) throw IoError(file_message(path, "no such file"));
    if (fs::is_directory(st)) throw IoError(file_message(path, "is a directory, not a mesh file"));

    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) throw IoError(file_message(path, std::string("cannot open: ") + std::strerror(errno)));
    std::string data;
    char chunk[1 << 16];
    // Reading in chunks rather than by the reported size also works for
    // pipes and files that change size; the string grows geometrically.
    for (;;) {
        const size_t n = std::fread(chunk, 1, sizeof chunk, f);
        data.append(chunk, n);
        if (n < sizeof chunk) break;
    }
    const bool failed = std::ferror(f) != 0;
    const int err = errno;
    std::fclose(f);
    if (failed) throw IoError(file_message(path, std::string("cannot read: ") + std::strerror(err)));
    return data;
}

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

/// Parses a whole token as a float. Goes through double so that values
/// beyond float range become +-inf (then rejected as non-finite) instead of
/// failing as "not a number".
bool parse_float(std::string_view tok, float& out)
{
    if (!tok.empty() && tok.front() == '+') tok.remove_prefix(1);  // from_chars rejects '+'
    if (tok.empty()) return false;
    double d = 0.0;
    const auto [ptr, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), d);
    if (ptr != tok.data() + tok.size()) return false;
    if (ec == std::errc::result_out_of_range) {
        // Overflow or underflow of double itself: strtod saturates properly
        // (the token is followed by a delimiter, so it stops at its end).
        d = std::strtod(std::string(tok).c_str(), nullptr);
    } else if (ec != std::errc()) {
        return false;
    }
    constexpr double fmax = std::numeric_limits<float>::max();
    if (std::isnan(d)) out = std::numeric_limits<float>::quiet_NaN();
    else if (d > fmax) out = std::numeric_limits<float>::infinity();
    else if (d < -fmax) out = -std::numeric_limits<float>::infinity();
    else out = static_cast<float>(d);
    return true;
}

/// Parses a whole token as a (signed) integer; PLY and OFF writers sometimes
/// print integral values as "3.0", which is accepted too.
bool parse_int(std::string_view tok, long long& out)
{
    if (!tok.empty() && tok.front() == '+') tok.remove_prefix(1);
    if (tok.empty()) return false;
    const char* end = tok.data() + tok.size();
    const auto [ptr, ec] = std::from_chars(tok.data(), end, out);
    if (ec == std::errc() && ptr == end) return true;
    double d = 0.0;
    const auto r = std::from_chars(tok.data(), end, d);
    if (r.ec != std::errc() || r.ptr != end) return false;
    if (!(std::fabs(d) < 9.0e18) || d != std::floor(d)) return false;
    out = static_cast<long long>(d);
    return true;
}

/// Lines of an in-memory text, without their line terminator, numbered from 1.
class LineReader {
public:
    LineReader(const char* begin, const char* end) : p_(begin), end_(end) {}

    bool next(std::string_view& line)
    {
        if (p_ >= end_) return false;
        const char* nl = static_cast<const char*>(std::memchr(p_, '\n', size_t(end_ - p_)));
        const char* stop = nl ? nl : end_;
        line = std::string_view(p_, size_t(stop - p_));
        p_ = nl ? nl + 1 : end_;
        ++number_;
        return true;
    }
    size_t number() const { return number_; }
    const char* position() const { return p_; }

private:
    const char* p_;
    const char* end_;
    size_t number_ = 0;
};

/// Whitespace-separated tokens of one line.
class Tokens {
public:
    explicit Tokens(std::string_view line) : s_(line) {}

    bool next(std::string_view& tok)
    {
        while (i_ < s_.size() && is_space(s_[i_])) ++i_;
        if (i_ >= s_.size()) return false;
        const size_t start = i_;
        while (i_ < s_.size() && !is_space(s_[i_])) ++i_;
        tok = s_.substr(start, i_ - start);
        return true;
    }
    bool empty()
    {
        while (i_ < s_.size() && is_space(s_[i_])) ++i_;
        return i_ >= s_.size();
    }

private:
    std::string_view s_;
    size_t i_ = 0;
};

/// Cuts a '#' comment (OBJ, OFF) off a line.
std::string_view strip_comment(std::string_view line)
{
    const size_t hash = line.find('#');
    return hash == std::string_view::npos ? line : line.substr(0, hash);
}

/// Adds one polygon, keeping the file's vertex order (and so its winding):
/// triangles and quads as they are, larger polygons as a fan around their
/// first vertex. The caller has checked size >= 3.
void add_polygon(Mesh& mesh, const std::vector<uint32_t>& v)
{
    if (v.size() == 3) {
        mesh.triangles.emplace_back(v[0], v[1], v[2]);
    } else if (v.size() == 4) {
        mesh.quads.emplace_back(v[0], v[1], v[2], v[3]);
    } else {
        for (size_t i = 1; i + 1 < v.size(); ++i) mesh.triangles.emplace_back(v[0], v[i], v[i + 1]);
    }
}

/// `where` is a message prefix ("line 7: ") or empty.
void check_finite(const std::string& path, const std::string& where, size_t index, const openvdb::Vec3s& p)
{
    if (std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2])) return;
    char coords[96];
    std::snprintf(coords, sizeof coords, "(%g, %g, %g)", double(p[0]), double(p[1]), double(p[2]));
    input_error(path, where + "vertex " + std::to_string(index) + " is not finite " + coords);
}

void check_not_empty(const std::string& path, const Mesh& mesh)
{
    if (mesh.points.empty()) input_error(path, "mesh has no vertices");
    if (mesh.polygon_count() == 0) input_error(path, "mesh has no polygons");
}

// ---- OBJ ----------------------------------------------------------------------

/// The vertex number of an OBJ face reference ("7", "7/2", "7/2/5", "7//5"),
/// as a 0-based index. Negative numbers count back from the last vertex read.
uint32_t obj_vertex_ref(const std::string& path, size_t line, std::string_view tok, size_t nverts)
{
    const char* end = tok.data() + tok.size();
    const char* begin = tok.data();
    if (begin < end && *begin == '+') ++begin;
    long long n = 0;
    const auto [ptr, ec] = std::from_chars(begin, end, n);
    bool ok = ec == std::errc() && (ptr == end || *ptr == '/');
    // The texture and normal references are not used, but still have to be
    // numbers: anything else means the line is not what it claims to be.
    for (const char* q = ptr; ok && q < end; ++q) {
        ok = *q == '/' || *q == '-' || (*q >= '0' && *q <= '9');
    }
    if (!ok) parse_error(path, line_prefix(line) + "bad face vertex " + quote(tok));
    if (n == 0) parse_error(path, line_prefix(line) + "face vertex index 0 (OBJ indices start at 1)");

    // OBJ only lets faces refer to vertices already defined, which is what
    // every exporter writes; checking here gives the line of a bad index.
    const long long count = static_cast<long long>(nverts);
    const long long index = n > 0 ? n - 1 : count + n;
    if (index < 0 || index >= count) {
        input_error(path,
                    line_prefix(line) + "face vertex index " + std::to_string(n) + " out of range (" +
                        std::to_string(nverts) + " vertices so far)");
    }
    return static_cast<uint32_t>(index);
}

Mesh read_obj(const std::string& path, const std::string& data)
{
    Mesh mesh;
    LineReader lines(data.data(), data.data() + data.size());
    std::string_view line;
    std::vector<uint32_t> face;
    while (lines.next(line)) {
        Tokens tokens(strip_comment(line));
        std::string_view tok;
        if (!tokens.next(tok)) continue;
        const size_t ln = lines.number();

        if (tok == "v") {
            openvdb::Vec3s p;
            for (int k = 0; k < 3; ++k) {
                if (!tokens.next(tok)) parse_error(path, line_prefix(ln) + "vertex needs 3 coordinates");
                if (!parse_float(tok, p[k])) {
                    parse_error(path, line_prefix(ln) + "bad vertex coordinate " + quote(tok));
                }
            }
            // A 4th value (w) or 3 more (vertex colours, a common extension)
            // may follow; they do not change the position.
            check_finite(path, line_prefix(ln), mesh.points.size(), p);
            mesh.points.push_back(p);
        } else if (tok == "f") {
            face.clear();
            while (tokens.next(tok)) face.push_back(obj_vertex_ref(path, ln, tok, mesh.points.size()));
            if (face.size() < 3) {
                parse_error(path,
                            line_prefix(ln) + "face with " + std::to_string(face.size()) +
                                " vertices (at least 3 needed)");
            }
            add_polygon(mesh, face);
        } else {
            // vt, vn, g, o, s, usemtl, mtllib, l, curves, ...: not geometry a
            // level set is made of. A line that does not even start with a
            // directive name, however, is not OBJ.
            const unsigned char c0 = static_cast<unsigned char>(tok.front());
            if (!std::isalpha(c0) && c0 != '_') {
                parse_error(path, line_prefix(ln) + "unexpected " + quote(tok) + ", expected a directive");
            }
        }
    }
    check_not_empty(path, mesh);
    return mesh;
}

// ---- PLY ----------------------------------------------------------------------

enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

bool ply_type(std::string_view name, PlyType& t)
{
    struct Entry {
        std::string_view name;
        PlyType type;
    };
    static constexpr Entry table[] = {
        {"char", PlyType::Int8},       {"int8", PlyType::Int8},       {"uchar", PlyType::UInt8},
        {"uint8", PlyType::UInt8},     {"short", PlyType::Int16},     {"int16", PlyType::Int16},
        {"ushort", PlyType::UInt16},   {"uint16", PlyType::UInt16},   {"int", PlyType::Int32},
        {"int32", PlyType::Int32},     {"uint", PlyType::UInt32},     {"uint32", PlyType::UInt32},
        {"float", PlyType::Float32},   {"float32", PlyType::Float32}, {"double", PlyType::Float64},
        {"float64", PlyType::Float64},
    };
    for (const Entry& e : table) {
        if (e.name == name) {
            t = e.type;
            return true;
        }
    }
    return false;
}

size_t ply_size(PlyType t)
{
    switch (t) {
    case PlyType::Int8:
    case PlyType::UInt8: return 1;
    case PlyType::Int16:
    case PlyType::UInt16: return 2;
    case PlyType::Int32:
    case PlyType::UInt32:
    case PlyType::Float32: return 4;
    case PlyType::Float64: return 8;
    }
    return 0;
}

bool ply_is_integer(PlyType t) { return t != PlyType::Float32 && t != PlyType::Float64; }

/// The sized name of a type, whichever of its two names the header used.
std::string_view ply_type_name(PlyType t)
{
    switch (t) {
    case PlyType::Int8: return "int8";
    case PlyType::UInt8: return "uint8";
    case PlyType::Int16: return "int16";
    case PlyType::UInt16: return "uint16";
    case PlyType::Int32: return "int32";
    case PlyType::UInt32: return "uint32";
    case PlyType::Float32: return "float32";
    case PlyType::Float64: return "float64";
    }
    return "";
}

/// What a property is used for; everything else is skipped.
enum class PlyRole { Skip, X, Y, Z, FaceIndices };

/// What the file is read for: a mesh (positions and faces) or the vertex
/// element's scalar properties as columns (a points file; faces skipped).
enum class PlyRead { Mesh, Columns };

struct PlyProperty {
    std::string name;
    bool is_list = false;
    PlyType count_type = PlyType::UInt8;  // lists only
    PlyType type = PlyType::Float32;      // value type, or list item type
    PlyRole role = PlyRole::Skip;
    int column = -1;  // PlyRead::Columns: the column this vertex scalar fills
};

struct PlyElement {
    std::string name;
    size_t line = 0;  // of its "element" header line, for messages
    size_t count = 0;
    size_t capacity = 0;  // count, bounded by what the data can hold (bound_counts)
    std::vector<PlyProperty> properties;
    bool is_vertex() const { return name == "vertex"; }
    bool is_face() const { return name == "face"; }
};

enum class PlyFormat { Ascii, BinaryLE, BinaryBE };

struct PlyHeader {
    PlyFormat format = PlyFormat::Ascii;
    std::vector<PlyElement> elements;
    size_t vertex_count = 0;
    size_t face_count = 0;
    size_t vertex_capacity = 0;  // the counts bounded by the file's size, to reserve
    size_t face_capacity = 0;
    size_t data_offset = 0;  // first byte after "end_header\n"
    size_t data_line = 0;    // line number of the first data line (ascii)
};

/// The fewest bytes one item of `e` takes: each binary scalar its size (a
/// list at least its count), each ascii value a character and a separator.
size_t min_item_bytes(const PlyElement& e, PlyFormat format)
{
    size_t n = 0;
    for (const PlyProperty& p : e.properties) {
        n += format == PlyFormat::Ascii ? 2 : ply_size(p.is_list ? p.count_type : p.type);
    }
    return n;
}

/// Bounds each element's count by what the data after the header can hold,
/// for what is reserved before reading: a corrupt or hostile count (a few
/// bytes announcing 10^11 vertices) then fails where the data ends ("vertex
/// 2 of 100000000000: unexpected end of file"), not in an allocation. An
/// element of items without properties (nothing to read, any count) is
/// refused.
void bound_counts(const std::string& path, PlyHeader& h, size_t data_bytes)
{
    for (PlyElement& e : h.elements) {
        const size_t item = min_item_bytes(e, h.format);
        if (item == 0 && e.count > 0) {
            parse_error(path, line_prefix(e.line) + "element '" + e.name + "' has items but no properties");
        }
        // +1: an ascii file's last value may end without a separator.
        e.capacity = item == 0 ? 0 : std::min(e.count, (data_bytes + 1) / item);
    }
}

PlyHeader read_ply_header(const std::string& path, const std::string& data, PlyRead mode)
{
    PlyHeader h;
    LineReader lines(data.data(), data.data() + data.size());
    std::string_view line;
    std::string_view tok;

    if (!lines.next(line) || !Tokens(line).next(tok) || tok != "ply") {
        parse_error(path, "line 1: not a PLY file (no 'ply' magic)");
    }
    bool have_format = false;
    bool ended = false;
    int columns = 0;
    while (lines.next(line)) {
        const size_t ln = lines.number();
        const std::string at = line_prefix(ln);
        Tokens tokens(line);
        if (!tokens.next(tok)) continue;

        if (tok == "comment" || tok == "obj_info") continue;
        if (tok == "end_header") {
            ended = true;
            break;
        }
        if (tok == "format") {
            std::string_view fmt;
            if (!tokens.next(fmt)) parse_error(path, at + "format line without a format");
            if (fmt == "ascii") h.format = PlyFormat::Ascii;
            else if (fmt == "binary_little_endian") h.format = PlyFormat::BinaryLE;
            else if (fmt == "binary_big_endian") h.format = PlyFormat::BinaryBE;
            else parse_error(path, at + "unknown PLY format " + quote(fmt));
            have_format = true;
        } else if (tok == "element") {
            std::string_view name;
            std::string_view count;
            long long n = 0;
            if (!tokens.next(name) || !tokens.next(count)) {
                parse_error(path, at + "element line needs a name and a count");
            }
            if (!parse_int(count, n) || n < 0) parse_error(path, at + "bad element count " + quote(count));
            PlyElement e;
            e.name = std::string(name);
            e.line = ln;
            e.count = static_cast<size_t>(n);
            h.elements.push_back(std::move(e));
        } else if (tok == "property") {
            if (h.elements.empty()) parse_error(path, at + "property before any element");
            PlyElement& e = h.elements.back();
            PlyProperty p;
            std::string_view t1;
            if (!tokens.next(t1)) parse_error(path, at + "property line without a type");
            if (t1 == "list") {
                std::string_view ct;
                std::string_view it;
                p.is_list = true;
                if (!tokens.next(ct) || !tokens.next(it)) {
                    parse_error(path, at + "list property needs a count type and an item type");
                }
                if (!ply_type(ct, p.count_type)) parse_error(path, at + "unknown PLY type " + quote(ct));
                if (!ply_is_integer(p.count_type)) parse_error(path, at + "list count type must be an integer");
                if (!ply_type(it, p.type)) parse_error(path, at + "unknown PLY type " + quote(it));
            } else if (!ply_type(t1, p.type)) {
                parse_error(path, at + "unknown PLY type " + quote(t1));
            }
            std::string_view name;
            if (!tokens.next(name)) parse_error(path, at + "property line without a name");
            p.name = std::string(name);

            if (e.is_vertex() && (p.name == "x" || p.name == "y" || p.name == "z")) {
                if (p.is_list) parse_error(path, at + "vertex property '" + p.name + "' must not be a list");
                p.role = p.name == "x" ? PlyRole::X : p.name == "y" ? PlyRole::Y : PlyRole::Z;
            } else if (e.is_face() && p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) {
                p.role = PlyRole::FaceIndices;
            }
            for (const PlyProperty& q : e.properties) {
                const bool same_role = q.role != PlyRole::Skip && q.role == p.role;
                const bool same_column = mode == PlyRead::Columns && e.is_vertex() && q.name == p.name;
                if (same_role || same_column) {
                    parse_error(path, at + "duplicate property '" + p.name + "' in element " + e.name);
                }
            }
            // Vertex lists are not columns; they are skipped like faces.
            if (mode == PlyRead::Columns && e.is_vertex() && !p.is_list) p.column = columns++;
            e.properties.push_back(std::move(p));
        } else {
            parse_error(path, at + "unexpected " + quote(tok) + " in PLY header");
        }
    }
    if (!ended) parse_error(path, line_prefix(lines.number()) + "no 'end_header' line: truncated PLY header");
    if (!have_format) parse_error(path, line_prefix(lines.number()) + "PLY header has no 'format' line");

    bool seen_vertex = false;
    bool seen_face = false;
    for (const PlyElement& e : h.elements) {
        if (e.is_vertex()) {
            if (seen_vertex) parse_error(path, line_prefix(e.line) + "PLY header has two 'vertex' elements");
            seen_vertex = true;
            int found = 0;
            for (const PlyProperty& p : e.properties) {
                found += p.role == PlyRole::X || p.role == PlyRole::Y || p.role == PlyRole::Z;
            }
            if (found != 3) {
                parse_error(path, line_prefix(e.line) + "PLY vertex element lacks one of the properties x, y, z");
            }
            h.vertex_count = e.count;
        } else if (e.is_face() && mode == PlyRead::Mesh) {
            if (seen_face) parse_error(path, line_prefix(e.line) + "PLY header has two 'face' elements");
            seen_face = true;
            const bool has_list = std::any_of(e.properties.begin(), e.properties.end(),
                                              [](const PlyProperty& p) { return p.role == PlyRole::FaceIndices; });
            if (!has_list && e.count > 0) {
                parse_error(path, line_prefix(e.line) + "PLY face element has no list property 'vertex_indices'");
            }
            h.face_count = e.count;
        }
    }
    if (!seen_vertex && mode == PlyRead::Columns) {
        parse_error(path, line_prefix(lines.number()) + "PLY header has no 'vertex' element");
    }
    h.data_offset = size_t(lines.position() - data.data());
    h.data_line = lines.number() + 1;
    bound_counts(path, h, data.size() - h.data_offset);
    for (const PlyElement& e : h.elements) {
        if (e.is_vertex()) h.vertex_capacity = e.capacity;
        if (e.is_face()) h.face_capacity = e.capacity;
    }
    return h;
}

/// Reads polygons and points into a mesh; shared by the ascii and binary
/// PLY readers so that both check the same things in the same words.
class PlyMeshBuilder {
public:
    static constexpr bool kFaces = true;

    PlyMeshBuilder(const std::string& path, const PlyHeader& h) : path_(path), nverts_(h.vertex_count)
    {
        mesh_.points.reserve(h.vertex_capacity);
        mesh_.triangles.reserve(h.face_capacity);
    }

    void begin_vertex() { p_ = openvdb::Vec3s(0.0f); }
    void scalar(const PlyProperty& prop, float v)
    {
        if (prop.role != PlyRole::Skip) p_[int(prop.role) - int(PlyRole::X)] = v;
    }
    /// `where`: message prefix naming the line (ascii) or the element.
    void end_vertex(const std::string& where)
    {
        check_finite(path_, where, mesh_.points.size(), p_);
        mesh_.points.push_back(p_);
    }
    void check_face_size(const std::string& where, long long n) const
    {
        if (n < 3) {
            parse_error(path_, where + "polygon with " + std::to_string(n) + " vertices (at least 3 needed)");
        }
    }
    /// Indices are checked against the header's vertex count, which is known
    /// before any face is read whatever the element order.
    void add_index(const std::string& where, double value)
    {
        if (value != std::floor(value)) {
            parse_error(path_, where + "vertex index " + std::to_string(value) + " is not an integer");
        }
        if (value < 0.0 || value >= static_cast<double>(nverts_)) {
            input_error(path_,
                        where + "vertex index " + std::to_string(static_cast<long long>(value)) + " out of range (" +
                            std::to_string(nverts_) + " vertices)");
        }
        face_.push_back(static_cast<uint32_t>(value));
    }
    void begin_face() { face_.clear(); }
    void end_face() { add_polygon(mesh_, face_); }

    Mesh finish()
    {
        check_not_empty(path_, mesh_);
        return std::move(mesh_);
    }

private:
    const std::string& path_;
    size_t nverts_;
    Mesh mesh_;
    openvdb::Vec3s p_{0.0f};
    std::vector<uint32_t> face_;
};

/// Fills the vertex element's scalar columns; faces are skipped.
class PlyColumnsBuilder {
public:
    static constexpr bool kFaces = false;

    explicit PlyColumnsBuilder(const PlyHeader& h)
    {
        for (const PlyElement& e : h.elements) {
            if (!e.is_vertex()) continue;
            for (const PlyProperty& p : e.properties) {
                if (p.column < 0) continue;
                out_.names.push_back(p.name);
                out_.types.push_back(std::string(ply_type_name(p.type)));
                out_.values.emplace_back().reserve(e.capacity);
            }
        }
    }
    void begin_vertex() {}
    void scalar(const PlyProperty& prop, float v)
    {
        if (prop.column >= 0) out_.values[size_t(prop.column)].push_back(v);
    }
    void end_vertex(const std::string&) {}
    void check_face_size(const std::string&, long long) const {}
    void add_index(const std::string&, double) {}
    void begin_face() {}
    void end_face() {}

    PlyVertices finish() { return std::move(out_); }

private:
    PlyVertices out_;
};

std::string item_name(const PlyElement& e, size_t i) { return e.name + " " + std::to_string(i); }

/// Whether a property's value is read (not only stepped over).
bool wanted(const PlyProperty& p) { return p.role != PlyRole::Skip || p.column >= 0; }

template <typename Builder>
auto read_ply_ascii(const std::string& path, const std::string& data, const PlyHeader& h, Builder& b)
{
    LineReader lines(data.data() + h.data_offset, data.data() + data.size());
    std::string_view line;
    std::string_view tok;

    // One element item per line, as every writer does: a missing or extra
    // value then shows up on the line where it happens instead of shifting
    // all that follows.
    for (const PlyElement& e : h.elements) {
        const bool is_vertex = e.is_vertex();
        for (size_t i = 0; i < e.count; ++i) {
            do {
                if (!lines.next(line)) {
                    parse_error(path,
                                line_prefix(h.data_line - 1 + lines.number()) + "unexpected end of file in " +
                                    item_name(e, i) + " of " + std::to_string(e.count));
                }
            } while (Tokens(line).empty());
            const std::string at = line_prefix(h.data_line - 1 + lines.number());
            Tokens tokens(line);
            auto need = [&](std::string_view& t) {
                if (!tokens.next(t)) parse_error(path, at + "too few values for " + item_name(e, i));
            };
            if (is_vertex) b.begin_vertex();
            for (const PlyProperty& prop : e.properties) {
                if (!prop.is_list) {
                    need(tok);
                    if (!wanted(prop)) continue;
                    float v = 0.0f;
                    if (!parse_float(tok, v)) {
                        parse_error(path,
                                    at + "bad value " + quote(tok) + " for property '" + prop.name + "' of " +
                                        item_name(e, i));
                    }
                    b.scalar(prop, v);
                    continue;
                }
                need(tok);
                long long n = 0;
                if (!parse_int(tok, n) || n < 0) parse_error(path, at + "bad list count " + quote(tok));
                const bool indices = Builder::kFaces && prop.role == PlyRole::FaceIndices;
                if (indices) {
                    b.check_face_size(at, n);
                    b.begin_face();
                }
                for (long long k = 0; k < n; ++k) {
                    need(tok);
                    if (!indices) continue;
                    long long idx = 0;
                    if (!parse_int(tok, idx)) parse_error(path, at + "bad vertex index " + quote(tok));
                    b.add_index(at, static_cast<double>(idx));
                }
                if (indices) b.end_face();
            }
            if (!tokens.empty()) parse_error(path, at + "too many values for " + item_name(e, i));
            if (is_vertex) b.end_vertex(at);
        }
    }
    return b.finish();
}

/// Cursor over binary PLY data in the file's byte order.
class BinaryReader {
public:
    BinaryReader(const std::string& path, const char* p, const char* end, bool swap)
        : path_(path), p_(p), end_(end), swap_(swap)
    {}

    /// Fails with the element item being read when fewer than `n` bytes remain.
    void need(size_t n, const PlyElement& e, size_t i) const
    {
        if (size_t(end_ - p_) < n) {
            parse_error(path_,
                        item_name(e, i) + " of " + std::to_string(e.count) +
                            ": unexpected end of file (truncated binary data)");
        }
    }
    /// The same for `n` items of `size` bytes, without overflow for a
    /// corrupt count.
    void need_items(size_t n, size_t size, const PlyElement& e, size_t i) const
    {
        if (n > size_t(end_ - p_) / size) need(size_t(end_ - p_) + 1, e, i);
    }
    void skip(size_t n) { p_ += n; }

    /// One value; the caller has checked the bytes are there. double holds
    /// every PLY scalar exactly.
    double read(PlyType t)
    {
        unsigned char b[8];
        const size_t n = ply_size(t);
        std::memcpy(b, p_, n);
        p_ += n;
        if (swap_) std::reverse(b, b + n);
        switch (t) {
        case PlyType::Int8: return as<int8_t>(b);
        case PlyType::UInt8: return as<uint8_t>(b);
        case PlyType::Int16: return as<int16_t>(b);
        case PlyType::UInt16: return as<uint16_t>(b);
        case PlyType::Int32: return as<int32_t>(b);
        case PlyType::UInt32: return as<uint32_t>(b);
        case PlyType::Float32: return as<float>(b);
        case PlyType::Float64: return as<double>(b);
        }
        return 0.0;
    }

private:
    template <typename T>
    static double as(const unsigned char* b)
    {
        T v;
        std::memcpy(&v, b, sizeof v);
        return static_cast<double>(v);
    }

    const std::string& path_;
    const char* p_;
    const char* end_;
    bool swap_;
};

bool host_is_little_endian()
{
    const uint16_t one = 1;
    unsigned char first = 0;
    std::memcpy(&first, &one, 1);
    return first == 1;
}

float to_float(double d)
{
    // A double vertex beyond float range becomes inf, which check_finite
    // reports, rather than undefined behaviour in the conversion.
    constexpr double fmax = std::numeric_limits<float>::max();
    if (d > fmax) return std::numeric_limits<float>::infinity();
    if (d < -fmax) return -std::numeric_limits<float>::infinity();
    return static_cast<float>(d);
}

template <typename Builder>
auto read_ply_binary(const std::string& path, const std::string& data, const PlyHeader& h, Builder& b)
{
    const bool file_little = h.format == PlyFormat::BinaryLE;
    BinaryReader r(path, data.data() + h.data_offset, data.data() + data.size(),
                   file_little != host_is_little_endian());

    for (const PlyElement& e : h.elements) {
        const bool is_vertex = e.is_vertex();
        // Elements of scalars only (vertices, usually) have a fixed size:
        // one bounds check per item instead of one per property.
        size_t fixed = 0;
        bool all_scalar = true;
        for (const PlyProperty& p : e.properties) {
            all_scalar = all_scalar && !p.is_list;
            fixed += ply_size(p.type);
        }
        for (size_t i = 0; i < e.count; ++i) {
            if (all_scalar) r.need(fixed, e, i);
            if (is_vertex) b.begin_vertex();
            for (const PlyProperty& prop : e.properties) {
                if (!prop.is_list) {
                    if (!all_scalar) r.need(ply_size(prop.type), e, i);
                    if (!wanted(prop)) r.skip(ply_size(prop.type));
                    else b.scalar(prop, to_float(r.read(prop.type)));
                    continue;
                }
                r.need(ply_size(prop.count_type), e, i);
                const double count = r.read(prop.count_type);
                if (count < 0.0) parse_error(path, item_name(e, i) + ": negative list count");
                const size_t n = static_cast<size_t>(count);
                const size_t item = ply_size(prop.type);
                r.need_items(n, item, e, i);
                if (!Builder::kFaces || prop.role != PlyRole::FaceIndices) {
                    r.skip(n * item);
                    continue;
                }
                const std::string at = item_name(e, i) + ": ";
                b.check_face_size(at, static_cast<long long>(n));
                b.begin_face();
                for (size_t k = 0; k < n; ++k) b.add_index(at, r.read(prop.type));
                b.end_face();
            }
            if (is_vertex) b.end_vertex("");
        }
    }
    return b.finish();
}

template <typename Builder>
auto read_ply_with(const std::string& path, const std::string& data, const PlyHeader& h, Builder& b)
{
    return h.format == PlyFormat::Ascii ? read_ply_ascii(path, data, h, b) : read_ply_binary(path, data, h, b);
}

Mesh read_ply(const std::string& path, const std::string& data)
{
    const PlyHeader h = read_ply_header(path, data, PlyRead::Mesh);
    PlyMeshBuilder b(path, h);
    return read_ply_with(path, data, h, b);
}

// ---- OFF ----------------------------------------------------------------------

/// Next line with content once '#' comments are removed; false at the end.
bool next_content_line(LineReader& lines, std::string_view& line)
{
    while (lines.next(line)) {
        line = strip_comment(line);
        if (!Tokens(line).empty()) return true;
    }
    return false;
}

/// "OFF" with the optional prefixes of the Geomview family: ST (texture
/// coordinates), C (colour), N (normal). Their extra per-vertex values follow
/// x y z and are ignored. 4OFF / nOFF (other dimensions) are not 3D meshes.
bool is_off_keyword(std::string_view tok, bool& unsupported)
{
    unsupported = false;
    if (tok.size() < 3 || tok.substr(tok.size() - 3) != "OFF") return false;
    std::string_view prefix = tok.substr(0, tok.size() - 3);
    if (prefix.substr(0, 2) == "ST") prefix.remove_prefix(2);
    if (!prefix.empty() && prefix.front() == 'C') prefix.remove_prefix(1);
    if (!prefix.empty() && prefix.front() == 'N') prefix.remove_prefix(1);
    unsupported = !prefix.empty();
    return true;
}

Mesh read_off(const std::string& path, const std::string& data)
{
    Mesh mesh;
    LineReader lines(data.data(), data.data() + data.size());
    std::string_view line;
    std::string_view tok;

    if (!next_content_line(lines, line)) parse_error(path, "line 1: no OFF header");
    Tokens header(line);
    header.next(tok);
    bool unsupported = false;
    if (is_off_keyword(tok, unsupported)) {
        if (unsupported) parse_error(path, line_prefix(lines.number()) + "unsupported OFF variant " + quote(tok));
        std::string_view next;
        Tokens peek = header;
        if (peek.next(next) && next == "BINARY") {
            parse_error(path, line_prefix(lines.number()) + "binary OFF is not supported");
        }
        // The counts may follow the keyword on the same line.
        if (header.empty()) {
            if (!next_content_line(lines, line)) {
                parse_error(path, line_prefix(lines.number()) + "unexpected end of file: no OFF counts");
            }
            header = Tokens(line);
        }
    } else {
        // The keyword is optional in the OFF format: the line is the counts.
        header = Tokens(line);
    }

    const std::string counts_at = line_prefix(lines.number());
    long long nv = 0;
    long long nf = 0;
    if (!header.next(tok) || !parse_int(tok, nv) || nv < 0 || !header.next(tok) || !parse_int(tok, nf) || nf < 0) {
        parse_error(path, counts_at + "expected vertex and face counts");
    }
    // The edge count (third number) is optional and unused.

    // Reserved only as far as the file could hold: a vertex line is at least
    // "x y z\n" (6 bytes), so a corrupt count in a small file reserves little.
    mesh.points.reserve(static_cast<size_t>(std::min<long long>(nv, static_cast<long long>(data.size() / 6))));
    for (long long i = 0; i < nv; ++i) {
        if (!next_content_line(lines, line)) {
            parse_error(path,
                        line_prefix(lines.number()) + "unexpected end of file after " + std::to_string(i) + " of " +
                            std::to_string(nv) + " vertices");
        }
        const std::string at = line_prefix(lines.number());
        Tokens tokens(line);
        openvdb::Vec3s p;
        for (int k = 0; k < 3; ++k) {
            if (!tokens.next(tok)) parse_error(path, at + "vertex needs 3 coordinates");
            if (!parse_float(tok, p[k])) parse_error(path, at + "bad vertex coordinate " + quote(tok));
        }
        check_finite(path, at, mesh.points.size(), p);
        mesh.points.push_back(p);
    }

    std::vector<uint32_t> face;
    for (long long i = 0; i < nf; ++i) {
        if (!next_content_line(lines, line)) {
            parse_error(path,
                        line_prefix(lines.number()) + "unexpected end of file after " + std::to_string(i) + " of " +
                            std::to_string(nf) + " faces");
        }
        const std::string at = line_prefix(lines.number());
        Tokens tokens(line);
        long long n = 0;
        tokens.next(tok);
        if (!parse_int(tok, n)) parse_error(path, at + "bad face vertex count " + quote(tok));
        if (n < 3) parse_error(path, at + "face with " + std::to_string(n) + " vertices (at least 3 needed)");
        face.clear();
        for (long long k = 0; k < n; ++k) {
            long long idx = 0;
            if (!tokens.next(tok)) parse_error(path, at + "face has fewer indices than its count says");
            if (!parse_int(tok, idx)) parse_error(path, at + "bad vertex index " + quote(tok));
            if (idx < 0 || idx >= nv) {
                input_error(path,
                            at + "vertex index " + std::to_string(idx) + " out of range (" + std::to_string(nv) +
                                " vertices)");
            }
            face.push_back(static_cast<uint32_t>(idx));
        }
        // A face colour may follow the indices; it is ignored.
        add_polygon(mesh, face);
    }
    check_not_empty(path, mesh);
    return mesh;
}

std::string lower_extension(const std::string& path)
{
    std::string ext = std::filesystem::path(path).extension().string();
    for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return ext;
}

} // namespace

PlyVertices read_ply_vertices(const std::string& path)
{
    const std::string data = read_file(path);
    const PlyHeader h = read_ply_header(path, data, PlyRead::Columns);
    PlyColumnsBuilder b(h);
    return read_ply_with(path, data, h, b);
}

Mesh make_mesh(const std::string& where, const std::vector<openvdb::Vec3s>& points, const std::vector<int>& face_counts,
               const std::vector<int>& face_indices)
{
    Mesh mesh;
    mesh.points = points;
    for (size_t i = 0; i < mesh.points.size(); ++i) check_finite(where, "", i, mesh.points[i]);
    size_t at = 0;
    std::vector<uint32_t> face;
    for (size_t f = 0; f < face_counts.size(); ++f) {
        const int n = face_counts[f];
        if (n < 3)
            input_error(where, "face " + std::to_string(f) + " has " + std::to_string(n) + " vertices (at least 3)");
        if (at + size_t(n) > face_indices.size())
            input_error(where,
                        "the face vertex counts add up to more than the " + std::to_string(face_indices.size()) +
                            " face vertex indices");
        face.clear();
        for (int k = 0; k < n; ++k, ++at) {
            const int v = face_indices[at];
            if (v < 0 || size_t(v) >= mesh.points.size())
                input_error(where,
                            "face " + std::to_string(f) + " vertex index " + std::to_string(v) + " out of range (" +
                                std::to_string(mesh.points.size()) + " points)");
            face.push_back(uint32_t(v));
        }
        add_polygon(mesh, face);
    }
    if (at != face_indices.size())
        input_error(where,
                    "the face vertex counts add up to " + std::to_string(at) + ", not the " +
                        std::to_string(face_indices.size()) + " face vertex indices");
    check_not_empty(where, mesh);
    return mesh;
}

Mesh read_mesh(const std::string& path)
{
    using Reader = Mesh (*)(const std::string&, const std::string&);
    const std::string ext = lower_extension(path);
    Reader reader = nullptr;
    if (ext == ".obj") reader = read_obj;
    else if (ext == ".ply") reader = read_ply;
    else if (ext == ".off") reader = read_off;
    else {
        throw IoError(file_message(path,
                                   "unknown mesh format " + quote(ext.empty() ? "(no extension)" : ext) +
                                       " (expected .obj, .ply or .off)"));
    }

    const std::string data = read_file(path);
    // An empty file is an empty mesh, whatever its format: the same
    // InputError as a file with a header and no polygons.
    if (std::all_of(data.begin(), data.end(), [](char c) { return c == '\n' || is_space(c); })) {
        input_error(path, "file is empty: no mesh");
    }
    return reader(path, data);
}

} // namespace cumulo::model
