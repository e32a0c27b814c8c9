/// @file test_memory.cpp
/// @brief check_memory: refusing what would not fit before allocating it.

#include "model_fixtures.h"
#include "temp_dir.h"

#include <cstdlib>

TEST_F(Model, CheckMemoryRefusesHugeAllocations)
{
    ASSERT_GT(available_memory_bytes(), 0.0);
    EXPECT_NO_THROW(check_memory(1024.0, "a tiny grid"));
    try {
        check_memory(1e18, "the test grid");
        ADD_FAILURE() << "no exception for 1e18 bytes";
    } catch (const cumulo::InputError& e) {
        const std::string msg = e.what();
        EXPECT_NE(msg.find("GiB"), std::string::npos) << msg;
        EXPECT_NE(msg.find("the test grid"), std::string::npos) << msg;
    }
    // The estimate grows with area and shrinks with voxel size.
    EXPECT_GT(estimate_band_bytes(2.0, 0.1, 6.0), estimate_band_bytes(1.0, 0.1, 6.0));
    EXPECT_NEAR(estimate_band_bytes(1.0, 0.05, 6.0) / estimate_band_bytes(1.0, 0.1, 6.0), 4.0, 1e-9);
    // A voxel size that would need far too much memory is refused before allocating.
    EXPECT_THROW(mesh_to_level_set(kitten(), longest_side(kitten()) / 900000.0), cumulo::InputError);
}

/// Sets an environment variable for one scope.
struct ScopedEnv {
    ScopedEnv(const char* name, const char* value) : name_(name)
    {
        if (const char* old = std::getenv(name)) old_ = old, had_ = true;
        ::setenv(name, value, 1);
    }
    ~ScopedEnv()
    {
        if (had_) ::setenv(name_, old_.c_str(), 1);
        else ::unsetenv(name_);
    }
    const char* name_;
    std::string old_;
    bool had_ = false;
};

TEST(Memory, ParsesSizesInBinaryMultiples)
{
    EXPECT_DOUBLE_EQ(parse_memory_size("1000"), 1000.0);
    EXPECT_DOUBLE_EQ(parse_memory_size("256M"), 256.0 * (1 << 20));
    EXPECT_DOUBLE_EQ(parse_memory_size("8G"), 8.0 * (1 << 30));
    EXPECT_DOUBLE_EQ(parse_memory_size("8GiB"), 8.0 * (1 << 30));
    EXPECT_DOUBLE_EQ(parse_memory_size("1.5 gb"), 1.5 * (1 << 30));
    EXPECT_DOUBLE_EQ(parse_memory_size("2k"), 2048.0);
    for (const char* bad : {"", "lots", "8X", "-1G", "0", "nan", "8GG"})
        EXPECT_THROW(parse_memory_size(bad), cumulo::InputError) << bad;
}

TEST(Memory, TheLimitVariableCapsWhatIsAvailable)
{
    const double machine = available_memory_bytes();
    ASSERT_GT(machine, double(64 << 20));
    {
        ScopedEnv env("CUMULO_MEMORY_LIMIT", "64M");
        const char* by = nullptr;
        EXPECT_DOUBLE_EQ(available_memory_bytes(&by), double(64 << 20));
        EXPECT_STREQ(by, "CUMULO_MEMORY_LIMIT");
        EXPECT_NO_THROW(check_memory(40.0 * (1 << 20), "a small grid"));
        try {
            check_memory(60.0 * (1 << 20), "the test grid");
            ADD_FAILURE() << "60 MiB passed a 64 MiB limit";
        } catch (const cumulo::InputError& e) {
            const std::string msg = e.what();
            EXPECT_NE(msg.find("60 MiB, more than 3/4 of the 64 MiB available (CUMULO_MEMORY_LIMIT)"),
                      std::string::npos)
                << msg;
        }
    }
    {
        // A limit above the machine's memory changes nothing.
        ScopedEnv env("CUMULO_MEMORY_LIMIT", "1000T");
        EXPECT_LT(available_memory_bytes(), 1000.0 * 1024 * 1024 * 1024 * 1024);
    }
    {
        ScopedEnv env("CUMULO_MEMORY_LIMIT", "plenty");
        try {
            (void)available_memory_bytes();
            ADD_FAILURE() << "no error for CUMULO_MEMORY_LIMIT=plenty";
        } catch (const cumulo::InputError& e) {
            EXPECT_NE(std::string(e.what()).find("CUMULO_MEMORY_LIMIT: 'plenty'"), std::string::npos) << e.what();
        }
    }
}

class CgroupMemory : public cumulo::test::TempDirTest {
protected:
    CgroupMemory() : TempDirTest("cgroup") {}
    /// Writes @a text to @a name under the folder, making its folders.
    void put(const std::string& name, const std::string& text)
    {
        std::filesystem::create_directories(std::filesystem::path(path(name)).parent_path());
        std::ofstream(path(name)) << text;
    }
};

TEST_F(CgroupMemory, V2TakesTheLeastLeftOverTheGroupAndItsAncestors)
{
    const std::string sys = path("sys");
    put("self_cgroup", "0::/farm/job7\n");
    // The job's own group: no limit; its parent: 8 GiB, 6 GiB used of which
    // 1 GiB is inactive file cache; the root: none.
    put("sys/memory.max", "max\n");
    put("sys/farm/job7/memory.max", "max\n");
    put("sys/farm/job7/memory.current", "1000\n");
    put("sys/farm/memory.max", std::to_string(8ull << 30) + "\n");
    put("sys/farm/memory.current", std::to_string(6ull << 30) + "\n");
    put("sys/farm/memory.stat", "anon 5\ninactive_file " + std::to_string(1ull << 30) + "\nactive_file 7\n");
    EXPECT_DOUBLE_EQ(cumulo::cgroup_memory_left(sys, path("self_cgroup")), double(3ull << 30));
    // A tighter limit on the job itself wins.
    put("sys/farm/job7/memory.max", std::to_string(1ull << 30) + "\n");
    EXPECT_DOUBLE_EQ(cumulo::cgroup_memory_left(sys, path("self_cgroup")), double(1ull << 30) - 1000.0);
}

TEST_F(CgroupMemory, V1ReadsTheMemoryControllersGroupAndIgnoresAnUnlimitedOne)
{
    const std::string sys = path("sys");
    put("self_cgroup", "4:memory:/job\n3:cpu,cpuacct:/other\n0::/\n");
    put("sys/memory/memory.limit_in_bytes", "9223372036854771712\n");  // the root: no limit
    put("sys/memory/memory.usage_in_bytes", "5\n");
    EXPECT_LT(cumulo::cgroup_memory_left(sys, path("self_cgroup")), 0.0);
    put("sys/memory/job/memory.limit_in_bytes", std::to_string(4ull << 30) + "\n");
    put("sys/memory/job/memory.usage_in_bytes", std::to_string(1ull << 30) + "\n");
    put("sys/memory/job/memory.stat", "cache 1\ntotal_inactive_file 1024\n");
    EXPECT_DOUBLE_EQ(cumulo::cgroup_memory_left(sys, path("self_cgroup")), double(3ull << 30) + 1024.0);
    // No cgroup file at all: no limit.
    EXPECT_LT(cumulo::cgroup_memory_left(sys, path("missing")), 0.0);
}
