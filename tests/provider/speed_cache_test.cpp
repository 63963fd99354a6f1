// The provider's speed kept between runs: used again within its age, per key, never from a
// broken file; written whole.
#include "provider/speed_cache.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>

namespace yafrid {
namespace {

namespace fs = std::filesystem;

class SpeedCacheTest : public ::testing::Test {
  protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("yafrid-speed-" + std::to_string(getpid()));
        fs::remove_all(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }
    fs::path dir_;
};

TEST_F(SpeedCacheTest, ASpeedIsUsedAgainWithinItsAgeAndForItsKeyOnly) {
    SpeedCache cache(dir_ / "sub" / "speed.json");  // its folder is made
    const int64_t day = 86'400'000, t = 1'000'000'000'000;
    EXPECT_FALSE(cache.get("build 1 threads 2", t, day));
    ASSERT_TRUE(cache.put("build 1 threads 2", 3.5, t).ok());
    ASSERT_TRUE(cache.put("build 1 threads 1", 1.75, t + 10).ok());  // the other key stays
    EXPECT_EQ(cache.get("build 1 threads 2", t + day, day), 3.5);
    EXPECT_EQ(cache.get("build 1 threads 1", t + 10, day), 1.75);
    EXPECT_FALSE(cache.get("build 1 threads 2", t + day + 1, day));  // too old
    EXPECT_FALSE(cache.get("build 1 threads 2", t - 1, day));        // from the future
    EXPECT_FALSE(cache.get("build 2 threads 2", t, day));            // another build
    for (const auto& e : fs::directory_iterator(dir_ / "sub"))       // no temporary file left
        EXPECT_EQ(e.path().filename(), "speed.json");
}

TEST_F(SpeedCacheTest, ABrokenFileIsNoSpeedAndIsReplaced) {
    fs::create_directories(dir_);
    SpeedCache cache(dir_ / "speed.json");
    for (const char* text : {"{", "[1, 2]", R"({"k": {"mpaths_per_second": "fast"}})",
                             R"({"k": {"mpaths_per_second": -1, "measured_ms": 5}})",
                             R"({"k": {"mpaths_per_second": 2, "measured_ms": 1.5}})"}) {
        std::ofstream(dir_ / "speed.json") << text;
        EXPECT_FALSE(cache.get("k", 10, 100)) << text;
    }
    ASSERT_TRUE(cache.put("k", 2.0, 10).ok());
    EXPECT_EQ(cache.get("k", 10, 100), 2.0);
}

}  // namespace
}  // namespace yafrid
