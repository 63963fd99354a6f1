// WorkHours (see work_hours.h).
#include "provider/work_hours.h"

#include <fmt/format.h>

#include <chrono>
#include <ctime>

namespace yafrid {

bool WorkHours::allows(int m) const {
    if (all_day()) return true;
    if (start_minute < end_minute) return m >= start_minute && m < end_minute;
    return m >= start_minute || m < end_minute;  // across midnight
}

namespace {

// "22" or "22:30" -> minutes of the day (24:00 allowed as the end of a day).
Result<int> parse_time(std::string_view t, std::string_view whole) {
    auto bad = [&] {
        return make_error(ErrorCode::kInvalidArgument,
                          "--hours '{}': expected HOUR-HOUR or H:MM-H:MM of local time, such as "
                          "22-7 (the night) or 9:30-17:00",
                          whole);
    };
    size_t colon = t.find(':');
    std::string_view h = t.substr(0, colon);
    std::string_view mm = colon == std::string_view::npos ? "0" : t.substr(colon + 1);
    if (h.empty() || mm.empty() || h.size() > 2 || mm.size() > 2) return bad();
    int hour = 0, minute = 0;
    for (char c : h) {
        if (c < '0' || c > '9') return bad();
        hour = hour * 10 + (c - '0');
    }
    for (char c : mm) {
        if (c < '0' || c > '9') return bad();
        minute = minute * 10 + (c - '0');
    }
    if (hour > 24 || minute > 59 || (hour == 24 && minute != 0)) return bad();
    return hour * 60 + minute;
}

}  // namespace

Result<WorkHours> WorkHours::parse(std::string_view text) {
    size_t dash = text.find('-');
    if (dash == std::string_view::npos)
        return make_error(ErrorCode::kInvalidArgument,
                          "--hours '{}': expected HOUR-HOUR, such as 22-7 (the night)", text);
    auto start = parse_time(text.substr(0, dash), text);
    if (!start.ok()) return start.error();
    auto end = parse_time(text.substr(dash + 1), text);
    if (!end.ok()) return end.error();
    WorkHours w{*start % 1440, *end % 1440};
    if (w.all_day() && *start == *end)
        return make_error(ErrorCode::kInvalidArgument,
                          "--hours '{}': the window is empty (start and end are the same time; "
                          "0-24 is all day)",
                          text);
    return w;
}

std::string WorkHours::to_string() const {
    if (all_day()) return "all day";
    return fmt::format("{:02}:{:02}-{:02}:{:02}", start_minute / 60, start_minute % 60,
                       end_minute / 60, end_minute % 60);
}

int64_t wall_clock_ms() {
    return std::chrono::duration_cast<std::chrono::milliseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
}

int local_minute_of_day(int64_t epoch_ms) {
    std::time_t t = static_cast<std::time_t>(epoch_ms / 1000);
    std::tm local{};
    localtime_r(&t, &local);
    return local.tm_hour * 60 + local.tm_min;
}

}  // namespace yafrid
