// Working hours: windows within a day and across midnight, and the texts that are refused.
#include "provider/work_hours.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <ctime>

namespace yafrid {
namespace {

TEST(WorkHoursTest, AWindowAcrossMidnightHoldsTheNight) {
    auto w = WorkHours::parse("22-7");
    ASSERT_TRUE(w.ok()) << w.error().message;
    EXPECT_EQ(w->to_string(), "22:00-07:00");
    EXPECT_TRUE(w->allows(22 * 60));
    EXPECT_TRUE(w->allows(23 * 60 + 59));
    EXPECT_TRUE(w->allows(0));
    EXPECT_TRUE(w->allows(6 * 60 + 59));
    EXPECT_FALSE(w->allows(7 * 60));  // the end is not included
    EXPECT_FALSE(w->allows(12 * 60));
    EXPECT_FALSE(w->allows(21 * 60 + 59));
}

TEST(WorkHoursTest, AWindowWithinADayAndMinutes) {
    auto w = WorkHours::parse("9:30-17:05");
    ASSERT_TRUE(w.ok()) << w.error().message;
    EXPECT_EQ(w->to_string(), "09:30-17:05");
    EXPECT_FALSE(w->allows(9 * 60 + 29));
    EXPECT_TRUE(w->allows(9 * 60 + 30));
    EXPECT_TRUE(w->allows(17 * 60 + 4));
    EXPECT_FALSE(w->allows(17 * 60 + 5));
    auto day = WorkHours::parse("0-24");
    ASSERT_TRUE(day.ok());
    EXPECT_TRUE(day->all_day());
    EXPECT_TRUE(day->allows(0) && day->allows(1439));
    EXPECT_TRUE(WorkHours{}.allows(720));  // the default: all day
}

TEST(WorkHoursTest, BadTextsAreRefusedSayingWhatIsExpected) {
    for (const char* bad : {"", "22", "25-7", "22-7-3", "a-b", "22:60-7", "-7", "22-", "24:30-1",
                            "123-4", "9:5x-10", "7-7"}) {
        auto w = WorkHours::parse(bad);
        ASSERT_FALSE(w.ok()) << bad;
        EXPECT_NE(w.error().message.find("--hours"), std::string::npos) << w.error().message;
    }
}

TEST(WorkHoursTest, TheMinuteOfTheDayIsOfLocalTime) {
    const char* old = std::getenv("TZ");
    std::string saved = old ? old : "";
    setenv("TZ", "UTC", 1);
    tzset();
    EXPECT_EQ(local_minute_of_day(int64_t(86400 + 3 * 3600 + 25 * 60) * 1000), 3 * 60 + 25);
    setenv("TZ", "UTC-2", 1);  // two hours east of UTC (POSIX signs are inverted)
    tzset();
    EXPECT_EQ(local_minute_of_day(int64_t(86400 + 3 * 3600 + 25 * 60) * 1000), 5 * 60 + 25);
    if (old)
        setenv("TZ", saved.c_str(), 1);
    else
        unsetenv("TZ");
    tzset();
}

}  // namespace
}  // namespace yafrid
