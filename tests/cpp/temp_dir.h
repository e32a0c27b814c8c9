/// @file temp_dir.h
/// @brief Test fixture base: a fresh temporary folder for each test, removed
///        after it (read-only permissions restored first).
#pragma once
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <utility>

namespace cumulo::test {

class TempDirTest : public ::testing::Test {
protected:
    explicit TempDirTest(std::string prefix) : prefix_(std::move(prefix)) {}

    void SetUp() override
    {
        // Time, a random number and a counter: unique across test processes
        // running at once (ctest -j) and across tests of one process.
        static std::atomic<unsigned> counter{0};
        std::random_device rd;
        const auto stamp = std::chrono::steady_clock::now().time_since_epoch().count();
        dir_ = std::filesystem::temp_directory_path() /
            ("cumulo_test_" + prefix_ + "_" + std::to_string(stamp) + "_" + std::to_string(rd()) + "_" +
             std::to_string(counter++));
        std::filesystem::create_directories(dir_);
    }

    void TearDown() override
    {
        std::error_code ec;
        std::filesystem::permissions(dir_, std::filesystem::perms::owner_all, std::filesystem::perm_options::add, ec);
        std::filesystem::remove_all(dir_, ec);
    }

    /// A path in the folder.
    std::string path(const std::string& name) const { return (dir_ / name).string(); }

    /// Writes @a content verbatim (binary-safe) and returns the file's path.
    std::string write(const std::string& name, const std::string& content) const
    {
        const std::filesystem::path p = dir_ / name;
        std::ofstream out(p, std::ios::binary);
        out.write(content.data(), std::streamsize(content.size()));
        return p.string();
    }

    std::filesystem::path dir_;

private:
    std::string prefix_;
};

} // namespace cumulo::test
