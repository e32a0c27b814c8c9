/// @file test_image.cpp
/// @brief Image files through OpenImageIO: EXR round trips (channel names,
///        half/float per channel, attributes, atomic writes), PNG previews
///        (over a background, sRGB), reading back, gobos, and file errors.
///
/// Every test writes into its own fresh temporary directory.

#include "temp_dir.h"
#include "cumulo/error.h"
#include "cumulo/io/image_io.h"

#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include <unistd.h>

namespace fs = std::filesystem;
namespace OIIO = OIIO_NAMESPACE;
using cumulo::io::ExrOptions;
using cumulo::io::Image;
using cumulo::io::read_gobo;
using cumulo::io::read_image;
using cumulo::io::write_exr;
using cumulo::io::write_png;

namespace {

float srgb_encode(float v)
{
    v = std::clamp(v, 0.0f, 1.0f);
    return v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}

/// cumulo's shipped OpenColorIO config (python/cumulo/ocio/config.ocio).
const cumulo::io::ColorConfig& colors()
{
    static const cumulo::io::ColorConfig config(CUMULO_OCIO_CONFIG);
    return config;
}
/// Linear Rec.709 through sRGB's un-tone-mapped view: the sRGB curve.
cumulo::io::Preview srgb_preview() { return {&colors(), "lin_rec709", "", ""}; }
cumulo::io::ColorIn rec709_in() { return {&colors(), "lin_rec709", ""}; }

bool on_path(const std::string& tool) { return std::system(("command -v " + tool + " >/dev/null 2>&1").c_str()) == 0; }

std::string run_capture(const std::string& command)
{
    std::string out;
    FILE* pipe = ::popen(command.c_str(), "r");
    if (!pipe) return out;
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, n);
    ::pclose(pipe);
    return out;
}

class ImageIo : public cumulo::test::TempDirTest {
protected:
    ImageIo() : TempDirTest("image") {}
    /// Names of everything in the test directory (hidden files included).
    std::set<std::string> listing() const
    {
        std::set<std::string> names;
        for (const auto& e : fs::directory_iterator(dir_)) names.insert(e.path().filename().string());
        return names;
    }
};

const std::vector<std::string> aov_channels = {"R", "G", "B", "A", "key.R", "key.G", "key.B", "Z"};

/// A 7x5 image (odd sizes catch stride mistakes) with distinct values per
/// pixel and channel; Z values that half could not hold.
Image make_aov_image()
{
    Image im(7, 5, aov_channels);
    for (int y = 0; y < im.height; ++y)
        for (int x = 0; x < im.width; ++x)
            for (int c = 0; c < im.channel_count(); ++c) {
                float v = 0.01f + 0.037f * float(x) + 0.113f * float(y) + 0.29f * float(c);
                if (im.channels[size_t(c)] == "Z") v = 1234.5678f + 0.001234f * float(x + 7 * y);
                im.at(x, y, c) = v;
            }
    return im;
}

/// Channel formats of a file as OIIO reports them, by channel name.
std::vector<std::pair<std::string, OIIO::TypeDesc>> file_channel_formats(const std::string& file)
{
    auto in = OIIO::ImageInput::open(file);
    EXPECT_TRUE(in) << OIIO::geterror();
    std::vector<std::pair<std::string, OIIO::TypeDesc>> out;
    if (!in) return out;
    const OIIO::ImageSpec& spec = in->spec();
    for (int c = 0; c < spec.nchannels; ++c) out.emplace_back(spec.channelnames[size_t(c)], spec.channelformat(c));
    in->close();
    return out;
}

void expect_same_values(const Image& written, const Image& read, bool half)
{
    ASSERT_EQ(read.width, written.width);
    ASSERT_EQ(read.height, written.height);
    for (int c = 0; c < written.channel_count(); ++c) {
        const std::string& name = written.channels[size_t(c)];
        const int rc = read.channel_index(name);
        ASSERT_GE(rc, 0) << name;
        const bool exact = !half || name == "Z";
        for (int y = 0; y < written.height; ++y)
            for (int x = 0; x < written.width; ++x) {
                const float w = written.at(x, y, c), r = read.at(x, y, rc);
                if (exact) EXPECT_EQ(r, w) << name << " at " << x << "," << y;
                else EXPECT_NEAR(r, w, 1e-3f * std::fabs(w)) << name << " at " << x << "," << y;
            }
    }
}

// ---- Image ----------------------------------------------------------------

TEST(ImageStruct, ConstructorAndChannelIndex)
{
    Image im(4, 3, {"R", "G", "B", "Z"});
    EXPECT_EQ(im.width, 4);
    EXPECT_EQ(im.height, 3);
    EXPECT_EQ(im.channel_count(), 4);
    EXPECT_EQ(im.data.size(), size_t(4 * 3 * 4));
    EXPECT_TRUE(std::all_of(im.data.begin(), im.data.end(), [](float v) { return v == 0.0f; }));
    EXPECT_EQ(im.channel_index("R"), 0);
    EXPECT_EQ(im.channel_index("Z"), 3);
    EXPECT_EQ(im.channel_index("A"), -1);
    im.at(3, 2, 1) = 5.0f;
    EXPECT_EQ(im.data[(2 * 4 + 3) * 4 + 1], 5.0f);
    EXPECT_THROW(Image(-1, 2, {"R"}), cumulo::InputError);
}

// ---- EXR --------------------------------------------------------------------

TEST_F(ImageIo, ExrRoundTripHalf)
{
    const Image im = make_aov_image();
    const std::string file = path("aov.exr");
    ExrOptions opt;
    opt.half = true;
    opt.attributes = {{"cumulo/settings", "{\"steps\": 64}"}};
    write_exr(file, im, opt);

    const Image back = read_image(file);
    const std::set<std::string> want(aov_channels.begin(), aov_channels.end());
    const std::set<std::string> got(back.channels.begin(), back.channels.end());
    EXPECT_EQ(got, want);
    EXPECT_EQ(back.channels.size(), aov_channels.size());
    expect_same_values(im, back, /*half=*/true);

    // Z stays float, colour channels are half.
    const auto formats = file_channel_formats(file);
    ASSERT_EQ(formats.size(), aov_channels.size());
    for (const auto& [name, type] : formats) {
        if (name == "Z") EXPECT_EQ(type, OIIO::TypeDesc::FLOAT) << name;
        else EXPECT_EQ(type, OIIO::TypeDesc::HALF) << name;
    }

    // Header attributes.
    auto in = OIIO::ImageInput::open(file);
    ASSERT_TRUE(in);
    EXPECT_EQ(in->spec().get_string_attribute("cumulo/settings"), "{\"steps\": 64}");
    EXPECT_EQ(in->spec().get_string_attribute("compression"), "zip");
    in->close();

    // Only the final file: no temporary left behind.
    EXPECT_EQ(listing(), std::set<std::string>{"aov.exr"});
}

TEST_F(ImageIo, ExrRoundTripFloatExact)
{
    const Image im = make_aov_image();
    const std::string file = path("aov_float.exr");
    ExrOptions opt;
    opt.half = false;
    opt.compression = "piz";
    write_exr(file, im, opt);
    const Image back = read_image(file);
    expect_same_values(im, back, /*half=*/false);
    for (const auto& [name, type] : file_channel_formats(file)) EXPECT_EQ(type, OIIO::TypeDesc::FLOAT) << name;
    EXPECT_EQ(listing(), std::set<std::string>{"aov_float.exr"});
}

TEST_F(ImageIo, ExrLayerDepthIsFloat)
{
    Image im(3, 2, {"R", "G", "B", "ZBack", "key.Z"});
    for (size_t i = 0; i < im.data.size(); ++i) im.data[i] = 1000.0f + 0.0001f * float(i);
    const std::string file = path("depth.exr");
    write_exr(file, im);
    for (const auto& [name, type] : file_channel_formats(file)) {
        const bool depth = name == "ZBack" || name == "key.Z";
        EXPECT_EQ(type, depth ? OIIO::TypeDesc::FLOAT : OIIO::TypeDesc::HALF) << name;
    }
    const Image back = read_image(file);
    for (const char* name : {"ZBack", "key.Z"}) {
        const int w = im.channel_index(name), r = back.channel_index(name);
        ASSERT_GE(r, 0) << name;
        for (int y = 0; y < im.height; ++y)
            for (int x = 0; x < im.width; ++x) EXPECT_EQ(back.at(x, y, r), im.at(x, y, w)) << name;
    }
}

TEST_F(ImageIo, ExrIinfoListsChannels)
{
    if (!on_path("iinfo")) GTEST_SKIP() << "iinfo is not on PATH";
    const std::string file = path("aov.exr");
    write_exr(file, make_aov_image());
    const std::string text = run_capture("iinfo -v '" + file + "' 2>&1");
    ASSERT_FALSE(text.empty());
    // The "channel list:" line names every channel.
    const size_t at = text.find("channel list:");
    ASSERT_NE(at, std::string::npos) << text;
    const std::string line = text.substr(at, text.find('\n', at) - at);
    for (const std::string& name : aov_channels) {
        // Whole names only: "R" must not be found inside "key.R".
        bool found = false;
        for (size_t p = line.find(name); p != std::string::npos; p = line.find(name, p + 1)) {
            const char before = p > 0 ? line[p - 1] : ' ';
            const char after = p + name.size() < line.size() ? line[p + name.size()] : ' ';
            if ((before == ' ' || before == ',' || before == ':') && after != '.' &&
                (after == ' ' || after == ',' || after == '(' || after == '\n')) {
                found = true;
                break;
            }
        }
        EXPECT_TRUE(found) << name << " not in: " << line;
    }
}

TEST_F(ImageIo, ExrOverwriteReplacesFile)
{
    const std::string file = path("frame.exr");
    Image a(2, 2, {"R", "G", "B"});
    std::fill(a.data.begin(), a.data.end(), 0.25f);
    write_exr(file, a);
    Image b(3, 1, {"Y"});
    std::fill(b.data.begin(), b.data.end(), 0.75f);
    write_exr(file, b);
    const Image back = read_image(file);
    EXPECT_EQ(back.width, 3);
    EXPECT_EQ(back.height, 1);
    ASSERT_EQ(back.channels, std::vector<std::string>{"Y"});
    EXPECT_EQ(back.data[0], 0.75f);
    EXPECT_EQ(listing(), std::set<std::string>{"frame.exr"});
}

TEST_F(ImageIo, ExrMissingFolderThrows)
{
    const std::string file = path("no/such/folder/out.exr");
    try {
        write_exr(file, make_aov_image());
        FAIL() << "no exception";
    } catch (const cumulo::IoError& e) {
        const std::string msg = e.what();
        EXPECT_EQ(msg.rfind(file + ": ", 0), 0u) << msg;
        EXPECT_NE(msg.find("does not exist"), std::string::npos) << msg;
    }
    EXPECT_TRUE(listing().empty());
}

TEST_F(ImageIo, ExrUnwritableFolderThrows)
{
    if (::geteuid() == 0) GTEST_SKIP() << "running as root: folder permissions do not apply";
    const fs::path locked = dir_ / "locked";
    fs::create_directories(locked);
    fs::permissions(locked, fs::perms::owner_read | fs::perms::owner_exec);
    const std::string file = (locked / "out.exr").string();
    EXPECT_THROW(write_exr(file, make_aov_image()), cumulo::IoError);
    const float bg[3] = {0, 0, 0};
    EXPECT_THROW(write_png((locked / "out.png").string(), make_aov_image(), bg, srgb_preview()), cumulo::IoError);
    fs::permissions(locked, fs::perms::owner_all);
    EXPECT_TRUE(fs::is_empty(locked));
}

TEST_F(ImageIo, ParentIsAFileThrows)
{
    // Works as root too: a regular file cannot hold files.
    const std::string blocker = path("blocker");
    std::ofstream(blocker) << "x";
    EXPECT_THROW(write_exr(blocker + "/out.exr", make_aov_image()), cumulo::IoError);
    EXPECT_EQ(listing(), std::set<std::string>{"blocker"});
}

TEST_F(ImageIo, ExrBadImageIsInputError)
{
    Image im(2, 2, {"R", "G"});
    im.data.pop_back();
    EXPECT_THROW(write_exr(path("bad.exr"), im), cumulo::InputError);
    Image dup(2, 2, {"R", "R"});
    EXPECT_THROW(write_exr(path("dup.exr"), dup), cumulo::InputError);
    EXPECT_TRUE(listing().empty());
}

// ---- PNG ----------------------------------------------------------------------

TEST_F(ImageIo, PngOverBackgroundAndSrgb)
{
    Image im(4, 1, {"R", "G", "B", "A"});
    const float px[4][4] = {
        {0.0f, 0.0f, 0.0f, 0.0f},     // fully transparent: the background
        {0.5f, 0.5f, 0.5f, 1.0f},     // opaque linear 0.5: sRGB 188
        {0.25f, 0.1f, 0.0f, 0.5f},    // half covered, premultiplied
        {2.0f, -1.0f, 0.0031f, 1.0f}, // clamped, linear segment
    };
    for (int x = 0; x < 4; ++x)
        for (int c = 0; c < 4; ++c) im.at(x, 0, c) = px[x][c];
    const float bg[3] = {0.2f, 0.4f, 0.8f};
    const std::string file = path("preview.png");
    write_png(file, im, bg, srgb_preview());
    EXPECT_EQ(listing(), std::set<std::string>{"preview.png"});

    auto in = OIIO::ImageInput::open(file);
    ASSERT_TRUE(in) << OIIO::geterror();
    const OIIO::ImageSpec spec = in->spec();
    EXPECT_EQ(spec.nchannels, 3);
    EXPECT_EQ(spec.format, OIIO::TypeDesc::UINT8);
    std::vector<uint8_t> raw(size_t(spec.width * spec.height * spec.nchannels));
    ASSERT_TRUE(in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, raw.data()));
    in->close();

    for (int c = 0; c < 3; ++c) EXPECT_EQ(int(raw[size_t(c)]), int(std::lround(srgb_encode(bg[c]) * 255)));
    for (int c = 0; c < 3; ++c) EXPECT_EQ(int(raw[size_t(3 + c)]), 188);
    for (int c = 0; c < 3; ++c) {
        const float want = px[2][c] + 0.5f * bg[c];
        EXPECT_EQ(int(raw[size_t(6 + c)]), int(std::lround(srgb_encode(want) * 255))) << c;
    }
    EXPECT_EQ(int(raw[9]), 255);
    EXPECT_EQ(int(raw[10]), 0);
    EXPECT_EQ(int(raw[11]), int(std::lround(12.92f * 0.0031f * 255)));

    // Read back through cumulo: linear again, within one 8-bit step.
    const Image back = read_image(file, rec709_in());
    ASSERT_EQ(back.width, 4);
    ASSERT_EQ(back.channels, (std::vector<std::string>{"R", "G", "B"}));
    for (int x = 0; x < 4; ++x)
        for (int c = 0; c < 3; ++c) {
            const float a = px[x][3];
            const float linear = std::clamp(px[x][c] + (1.0f - a) * bg[c], 0.0f, 1.0f);
            EXPECT_NEAR(srgb_encode(back.at(x, 0, c)), srgb_encode(linear), 1.0f / 255.0f) << x << "," << c;
        }
    // Without linearization: the encoded values / 255.
    const Image encoded = read_image(file);
    EXPECT_NEAR(encoded.at(1, 0, 0), 188.0f / 255.0f, 1e-6f);
}

TEST_F(ImageIo, PngWithoutAlphaIsOpaque)
{
    Image im(1, 1, {"B", "G", "R"});
    im.at(0, 0, 0) = 0.0f;
    im.at(0, 0, 1) = 0.5f;
    im.at(0, 0, 2) = 1.0f;
    const float bg[3] = {1, 1, 1};
    const std::string file = path("opaque.png");
    write_png(file, im, bg, srgb_preview());
    const Image back = read_image(file);
    ASSERT_EQ(back.channels, (std::vector<std::string>{"R", "G", "B"}));
    EXPECT_EQ(back.at(0, 0, 0), 1.0f);
    EXPECT_NEAR(back.at(0, 0, 1), 188.0f / 255.0f, 1e-6f);
    EXPECT_EQ(back.at(0, 0, 2), 0.0f);
}

TEST_F(ImageIo, PngNeedsRgb)
{
    Image im(2, 2, {"Y", "A"});
    const float bg[3] = {0, 0, 0};
    EXPECT_THROW(write_png(path("grey.png"), im, bg, srgb_preview()), cumulo::InputError);
    EXPECT_TRUE(listing().empty());
}

TEST_F(ImageIo, PngMissingFolderThrows)
{
    const float bg[3] = {0, 0, 0};
    EXPECT_THROW(write_png(path("nowhere/p.png"), make_aov_image(), bg, srgb_preview()), cumulo::IoError);
    EXPECT_TRUE(listing().empty());
}

// ---- gobos --------------------------------------------------------------------

/// Writes an 8-bit RGBA PNG (unassociated alpha, as PNG stores it) with OIIO.
void write_rgba_png(const std::string& file, int w, int h, const std::vector<uint8_t>& rgba)
{
    OIIO::ImageSpec spec(w, h, 4, OIIO::TypeDesc::UINT8);
    spec.attribute("oiio:UnassociatedAlpha", 1);
    auto out = OIIO::ImageOutput::create(file);
    ASSERT_TRUE(out) << OIIO::geterror();
    ASSERT_TRUE(out->open(file, spec)) << out->geterror();
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::UINT8, rgba.data())) << out->geterror();
    ASSERT_TRUE(out->close());
}

TEST_F(ImageIo, GoboFromAlphaAndLuminance)
{
    const int w = 8, h = 4;
    std::vector<uint8_t> rgba(size_t(w * h * 4));
    auto alpha_at = [](int x, int y) { return uint8_t((x * 32 + y * 9) % 256); };
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            uint8_t* p = &rgba[size_t((y * w + x) * 4)];
            p[0] = 255;                   // red
            p[1] = uint8_t(x * 30);       // green ramp
            p[2] = (y % 2) ? 255 : 0;     // blue stripes
            p[3] = alpha_at(x, y);
        }
    const std::string file = path("gobo.png");
    write_rgba_png(file, w, h, rgba);

    const cumulo::io::Gobo ga = read_gobo(file, /*use_alpha=*/true, rec709_in());
    ASSERT_EQ(ga.width, w);
    ASSERT_EQ(ga.height, h);
    ASSERT_EQ(ga.data.size(), size_t(w * h));
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            EXPECT_NEAR(ga.data[size_t(y * w + x)], float(alpha_at(x, y)) / 255.0f, 1e-6f) << x << "," << y;

    // Luminance of the linear, premultiplied colour.
    const cumulo::io::Gobo gl = read_gobo(file, /*use_alpha=*/false, rec709_in());
    ASSERT_EQ(gl.data.size(), size_t(w * h));
    auto lin = [](uint8_t v) {
        const float e = float(v) / 255.0f;
        return e <= 0.04045f ? e / 12.92f : std::pow((e + 0.055f) / 1.055f, 2.4f);
    };
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const uint8_t* p = &rgba[size_t((y * w + x) * 4)];
            const float a = float(p[3]) / 255.0f;
            const float want = a * (0.2126f * lin(p[0]) + 0.7152f * lin(p[1]) + 0.0722f * lin(p[2]));
            const float got = gl.data[size_t(y * w + x)];
            EXPECT_NEAR(got, want, 1e-4f) << x << "," << y;
            EXPECT_GE(got, 0.0f);
            EXPECT_LE(got, 1.0f);
        }
}

TEST_F(ImageIo, GoboWithoutAlphaUsesLuminance)
{
    Image im(3, 1, {"R", "G", "B"});
    const float vals[3][3] = {{1, 1, 1}, {0, 0, 0}, {4, 4, 4}};
    for (int x = 0; x < 3; ++x)
        for (int c = 0; c < 3; ++c) im.at(x, 0, c) = vals[x][c];
    const std::string file = path("rgb.exr");
    write_exr(file, im);
    for (bool use_alpha : {true, false}) {
        const cumulo::io::Gobo g = read_gobo(file, use_alpha, rec709_in());
        ASSERT_EQ(g.data.size(), 3u);
        EXPECT_NEAR(g.data[0], 1.0f, 1e-3f);
        EXPECT_EQ(g.data[1], 0.0f);
        EXPECT_EQ(g.data[2], 1.0f);  // clamped
    }
}

TEST_F(ImageIo, GoboSingleChannel)
{
    Image im(2, 1, {"Y"});
    im.data = {0.25f, -3.0f};
    const std::string file = path("grey.exr");
    write_exr(file, im);
    const cumulo::io::Gobo g = read_gobo(file, false, rec709_in());
    ASSERT_EQ(g.data.size(), 2u);
    EXPECT_EQ(g.data[0], 0.25f);
    EXPECT_EQ(g.data[1], 0.0f);
}

// ---- read errors ----------------------------------------------------------------

TEST_F(ImageIo, ReadMissingFileThrows)
{
    const std::string file = path("missing.png");
    try {
        read_image(file);
        FAIL() << "no exception";
    } catch (const cumulo::IoError& e) {
        EXPECT_EQ(std::string(e.what()).rfind(file + ": ", 0), 0u) << e.what();
    }
    EXPECT_THROW(read_gobo(file, true, rec709_in()), cumulo::IoError);
}

TEST_F(ImageIo, ReadNotAnImageThrows)
{
    const std::string file = path("text.png");
    std::ofstream(file) << "this is not a PNG file at all\n";
    EXPECT_THROW(read_image(file), cumulo::IoError);
    EXPECT_THROW(read_image(dir_.string()), cumulo::IoError);
}

TEST_F(ImageIo, ReadOnlyWhatTheNameSays)
{
    // OIIO alone reads a file its named reader refuses with any reader that
    // accepts it (fuzz_gobo_exr: a WebP named .exr): here a file must be
    // what its extension names, in a format cumulo reads.
    Image im(4, 2, {"R", "G", "B", "A"});
    for (size_t i = 0; i < im.data.size(); ++i) im.data[i] = float(i % 5) / 4.0f;
    const float bg[3] = {0, 0, 0};
    const std::string png = path("a.png");
    write_png(png, im, bg, srgb_preview());
    const std::string named_exr = path("a.exr");
    fs::copy_file(png, named_exr);
    try {
        read_image(named_exr);
        FAIL() << "a PNG named .exr was read";
    } catch (const cumulo::IoError& e) {
        EXPECT_NE(std::string(e.what()).find(named_exr + ": is named .exr but holds PNG data"), std::string::npos)
            << e.what();
    }
    EXPECT_THROW(read_gobo(named_exr, true, rec709_in()), cumulo::IoError);
    EXPECT_THROW(cumulo::io::read_attribute(named_exr, "Software"), cumulo::IoError);
    // No extension, or the extension in capitals: the contents decide.
    const Image ref = read_image(png);
    for (const char* name : {"a_png", "A.PNG"}) {
        fs::copy_file(png, path(name));
        const Image got = read_image(path(name));
        EXPECT_EQ(got.data, ref.data) << name;
    }
    // A format OIIO reads but cumulo does not: refused by name.
    auto out = OIIO::ImageOutput::create("bmp");
    ASSERT_TRUE(out);
    const std::string bmp = path("a.bmp");
    OIIO::ImageSpec spec(4, 2, 3, OIIO::TypeDesc::UINT8);
    std::vector<unsigned char> px(4 * 2 * 3, 128);
    ASSERT_TRUE(out->open(bmp, spec) && out->write_image(OIIO::TypeDesc::UINT8, px.data()) && out->close());
    try {
        read_image(bmp);
        FAIL() << "a BMP was read";
    } catch (const cumulo::IoError& e) {
        EXPECT_NE(std::string(e.what()).find("is a bmp image; cumulo reads OpenEXR"), std::string::npos) << e.what();
    }
}

TEST_F(ImageIo, MixedChannelFormatsReadAsTheyAreStored)
{
    // read_image reads the file's own layout and converts each channel
    // itself (OIIO's converting read allocates 256 scanlines at least):
    // half, float and 8-bit channels keep their values.
    const int w = 7, h = 3;
    OIIO::ImageSpec spec(w, h, 3, OIIO::TypeDesc::HALF);
    spec.channelnames = {"R", "G", "Z"};
    spec.channelformats = {OIIO::TypeDesc::HALF, OIIO::TypeDesc::HALF, OIIO::TypeDesc::FLOAT};
    std::vector<float> px(size_t(w * h * 3));
    for (size_t i = 0; i < px.size(); ++i) px[i] = i % 3 == 2 ? 1000.0f + 0.001f * float(i) : 0.25f * float(i % 7);
    const std::string exr = path("mixed.exr");
    auto out = OIIO::ImageOutput::create("openexr");
    ASSERT_TRUE(out && out->open(exr, spec) && out->write_image(OIIO::TypeDesc::FLOAT, px.data()) && out->close());
    const Image got = read_image(exr);
    ASSERT_EQ(got.width, w);
    ASSERT_EQ(got.channels.size(), 3u);
    for (size_t i = 0; i < px.size(); ++i) EXPECT_EQ(got.data[i], px[i]) << i;  // quarters are exact halves

    OIIO::ImageSpec bytes(w, h, 3, OIIO::TypeDesc::UINT8);
    std::vector<unsigned char> v(size_t(w * h * 3));
    for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<unsigned char>(i * 11);
    const std::string tif = path("bytes.tif");
    out = OIIO::ImageOutput::create("tiff");
    ASSERT_TRUE(out && out->open(tif, bytes) && out->write_image(OIIO::TypeDesc::UINT8, v.data()) && out->close());
    const Image got8 = read_image(tif);
    for (size_t i = 0; i < v.size(); ++i) EXPECT_FLOAT_EQ(got8.data[i], float(v[i]) / 255.0f) << i;
}

TEST_F(ImageIo, ReadTruncatedPngThrows)
{
    // A noisy image so the compressed data is long enough to cut.
    const int w = 64, h = 64;
    Image im(w, h, {"R", "G", "B"});
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (float& v : im.data) v = u(rng);
    const float bg[3] = {0, 0, 0};
    const std::string full = path("full.png");
    write_png(full, im, bg, srgb_preview());

    std::ifstream in(full, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    ASSERT_GT(bytes.size(), 1000u);
    const std::string cut = path("cut.png");
    std::ofstream(cut, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size() * 2 / 5));

    try {
        read_image(cut);
        FAIL() << "no exception";
    } catch (const cumulo::IoError& e) {
        EXPECT_EQ(std::string(e.what()).rfind(cut + ": ", 0), 0u) << e.what();
    }
    EXPECT_THROW(read_gobo(cut, false, rec709_in()), cumulo::IoError);
}

TEST_F(ImageIo, ReadTruncatedExrThrows)
{
    Image im(64, 64, {"R", "G", "B"});
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (float& v : im.data) v = u(rng);
    const std::string full = path("full.exr");
    write_exr(full, im);
    std::ifstream in(full, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const std::string cut = path("cut.exr");
    std::ofstream(cut, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size() * 2 / 5));
    EXPECT_THROW(read_image(cut), cumulo::IoError);
}

} // namespace
