/// @file test_compositing.cpp
/// @brief Deep merge against the analytic answer for overlapping homogeneous
///        samples, tidying, comp of light passes, display windows, and the
///        errors that name the file.
///
/// Homogeneous media (Kainz 2013): a sample [z0, z1] of extinction σ and
/// emission E has alpha 1 − e^{−σL} and premultiplied colour (E/σ) alpha.
/// Two overlapping samples A = [1, 3], B = [2, 4] are exactly three segments
/// ([1,2] A, [2,3] A+B with σ1+σ2, E1+E2, [3,4] B); OIIO's split (alpha
/// 1 − (1−a)^x) and merge_overlaps (log weights) are exact for them.

#include "cumulo/error.h"
#include "cumulo/io/compositing.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

namespace fs = std::filesystem;
using namespace cumulo;
using namespace cumulo::io;

namespace {

class Compositing : public ::testing::Test {
protected:
    void SetUp() override
    {
        static std::atomic<unsigned> counter{0};
        std::random_device rd;
        dir_ = fs::temp_directory_path() /
            ("cumulo_test_comp_" + std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()) + "_" +
             std::to_string(rd()) + "_" + std::to_string(counter++));
        fs::create_directories(dir_);
    }
    void TearDown() override
    {
        std::error_code ec;
        fs::remove_all(dir_, ec);
    }
    std::string path(const std::string& n) const { return (dir_ / n).string(); }
    fs::path dir_;
};

struct Seg {
    float z0, z1, sigma, emit;
};

/// A w x h deep image, every pixel holding the same samples (grey colour).
DeepImage uniform_deep(int w, int h, const std::vector<Seg>& segs)
{
    DeepImage d;
    d.width = w;
    d.height = h;
    d.channels = {"R", "G", "B", "A", "Z", "ZBack"};
    for (int p = 0; p < w * h; ++p) {
        d.offset.push_back(std::uint32_t(d.sample_count()));
        d.count.push_back(std::uint32_t(segs.size()));
        for (const Seg& s : segs) {
            const float a = 1.0f - std::exp(-s.sigma * (s.z1 - s.z0));
            const float c = s.emit / s.sigma * a;
            d.data.insert(d.data.end(), {c, c, c, a, s.z0, s.z1});
        }
    }
    return d;
}

/// Premultiplied colour and alpha of homogeneous segments, front to back.
std::pair<double, double> analytic(const std::vector<Seg>& segs)
{
    double c = 0, T = 1;
    for (const Seg& s : segs) {
        const double a = 1 - std::exp(-double(s.sigma) * (s.z1 - s.z0));
        c += T * s.emit / s.sigma * a;
        T *= 1 - a;
    }
    return {c, 1 - T};
}

} // namespace

TEST_F(Compositing, MergeOfOverlappingSamplesIsExactAndTidy)
{
    const Seg A{1, 3, 0.4f, 0.3f}, B{2, 4, 0.9f, 0.5f};
    write_deep_exr(path("a.exr"), uniform_deep(3, 2, {A}));
    write_deep_exr(path("b.exr"), uniform_deep(3, 2, {B}));
    deep_merge({path("a.exr"), path("b.exr")}, path("m.exr"));
    const DeepImage m = read_deep_exr(path("m.exr"));
    ASSERT_EQ(m.width, 3);
    ASSERT_EQ(m.height, 2);
    EXPECT_TRUE(is_tidy(m));
    EXPECT_EQ(m.count[0], 3u);  // [1,2] [2,3] [3,4]
    const auto [c, a] =
        analytic({{1, 2, A.sigma, A.emit}, {2, 3, A.sigma + B.sigma, A.emit + B.emit}, {3, 4, B.sigma, B.emit}});
    const Image f = deep_flatten(path("m.exr"));
    EXPECT_NEAR(f.at(1, 1, f.channel_index("R")), c, 1e-5);
    EXPECT_NEAR(f.at(1, 1, f.channel_index("A")), a, 1e-5);
    EXPECT_EQ(f.channel_index("ZBack"), -1);
}

TEST_F(Compositing, ReadingTidiesUnsortedAndRoundingOverlaps)
{
    DeepImage d = uniform_deep(1, 1, {{2, 3, 0.5f, 0.2f}, {1, 2.0000005f, 0.5f, 0.2f}});
    // write_deep_exr trusts its caller; this file is not tidy on purpose.
    write_deep_exr(path("messy.exr"), d);
    const DeepImage t = read_deep_exr(path("messy.exr"));
    EXPECT_TRUE(is_tidy(t));
    ASSERT_EQ(t.count[0], 2u);  // sorted; the 5e-7 overlap closed, not split
    EXPECT_EQ(t.data[4], 1.0f);
    EXPECT_EQ(t.data[5], 2.0f);
}

TEST_F(Compositing, ReadingSplitsRealOverlapsWithinOnePixel)
{
    const Seg A{1, 3, 0.4f, 0.3f}, B{2, 4, 0.9f, 0.5f};
    write_deep_exr(path("overlap.exr"), uniform_deep(2, 2, {A, B}));
    std::size_t untidy = 0;
    const DeepImage t = read_deep_exr(path("overlap.exr"), &untidy);
    EXPECT_EQ(untidy, 4u);
    EXPECT_TRUE(is_tidy(t));
    EXPECT_EQ(t.count[3], 3u);
    const auto [c, a] =
        analytic({{1, 2, A.sigma, A.emit}, {2, 3, A.sigma + B.sigma, A.emit + B.emit}, {3, 4, B.sigma, B.emit}});
    const Image f = deep_flatten(path("overlap.exr"));
    EXPECT_NEAR(f.at(0, 1, 0), c, 1e-5);
    EXPECT_NEAR(f.at(0, 1, 3), a, 1e-5);
}

TEST_F(Compositing, CompRegradesPassesLinearly)
{
    Image im(4, 3, {"R", "G", "B", "A", "key.R", "key.G", "key.B", "fill.R", "fill.G", "fill.B", "Z"});
    for (int y = 0; y < 3; ++y)
        for (int x = 0; x < 4; ++x) {
            const float k = 0.1f * float(x + 1), f = 0.05f * float(y + 1);
            const float v[11] = {k + f, k + 2 * f, k + 3 * f, 0.5f, k, k, k, f, 2 * f, 3 * f, 7.0f};
            for (int c = 0; c < 11; ++c) im.at(x, y, c) = v[c];
        }
    ExrOptions o;
    o.half = false;
    write_exr(path("in.exr"), im, o);
    EXPECT_EQ(light_passes(path("in.exr")), (std::vector<std::string>{"fill", "key"}));  // OIIO's order
    const Image same = comp(path("in.exr"), {});
    for (int c = 0; c < 4; ++c) EXPECT_NEAR(same.at(2, 1, c), im.at(2, 1, c), 1e-6);
    PassGrade g;
    g.name = "key";
    g.color[0] = 2.0f;
    g.intensity = 0.5f;
    const Image out = comp(path("in.exr"), {g});
    EXPECT_NEAR(out.at(2, 1, 0), 1.0f * 0.3f + 0.1f, 1e-6);          // key.R × 2 × 0.5 + fill.R
    EXPECT_NEAR(out.at(2, 1, 1), 0.5f * 0.3f + 0.2f, 1e-6);
    EXPECT_NEAR(out.at(2, 1, out.channel_index("key.G")), 0.15f, 1e-6);
    EXPECT_EQ(out.at(2, 1, 3), 0.5f);
    EXPECT_EQ(out.at(2, 1, out.channel_index("Z")), 7.0f);
    PassGrade bad;
    bad.name = "rim";
    try {
        comp(path("in.exr"), {bad});
        FAIL();
    } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find("passes: fill, key"), std::string::npos) << e.what();
    }
}

TEST_F(Compositing, ErrorsNameTheFile)
{
    Image flat(2, 2, {"R", "G", "B", "A"});
    write_exr(path("flat.exr"), flat);
    write_deep_exr(path("d.exr"), uniform_deep(2, 2, {{1, 2, 1, 1}}));
    write_deep_exr(path("big.exr"), uniform_deep(3, 2, {{1, 2, 1, 1}}));
    EXPECT_THROW(deep_flatten(path("flat.exr")), InputError);
    try {
        deep_merge({path("d.exr"), path("big.exr")}, path("m.exr"));
        FAIL();
    } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find("different resolutions"), std::string::npos) << e.what();
    }
    // Truncated: half of the file.
    std::ifstream in(path("big.exr"), std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(path("cut.exr"), std::ios::binary).write(bytes.data(), std::streamsize(bytes.size() / 2));
    try {
        deep_flatten(path("cut.exr"));
        FAIL();
    } catch (const IoError& e) {
        EXPECT_EQ(std::string(e.what()).rfind(path("cut.exr") + ": ", 0), 0u) << e.what();
    }
    EXPECT_THROW(deep_flatten(path("none.exr")), IoError);
    EXPECT_FALSE(fs::exists(path("m.exr")));
}

#ifdef CUMULO_SHARED_DATA
TEST_F(Compositing, TrunksDataWindowInsideTheDisplayWindow)
{
    const std::string trunks = CUMULO_SHARED_DATA "/exr/deep_lowres_Trunks.exr";
    if (!fs::exists(trunks)) GTEST_SKIP() << "no " << trunks;
    const Image f = deep_flatten(trunks);  // R,G,B,A,Z; no ZBack; rows 141.. stored
    EXPECT_EQ(f.width, 1024);
    EXPECT_EQ(f.height, 576);
    const int a = f.channel_index("A");
    double above = 0, inside = 0;
    for (int y = 0; y < 576; ++y)
        for (int x = 0; x < 1024; ++x) (y < 141 ? above : inside) += f.at(x, y, a);
    EXPECT_EQ(above, 0.0);
    EXPECT_GT(inside, 1000.0);
}
#endif
