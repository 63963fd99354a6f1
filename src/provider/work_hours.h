// When a provider may work: a daily window of local time ("22-7": from 22:00 to 07:00, across
// midnight; "9:30-17:00"), as the paper's OSCAR cluster rendered at night. Outside it the
// machine takes no work and its agent bids for none; what it renders when the window closes it
// finishes.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "util/error.h"

namespace yafrid {

struct WorkHours {
    int start_minute = 0, end_minute = 0;  // of the day; equal: all day
    bool all_day() const { return start_minute == end_minute; }
    // Whether minute `m` of the day (0..1439) is inside the window (start included, end not).
    bool allows(int m) const;
    // "H-H" or "H:MM-H:MM" (hours 0..24); errors say what is wrong with the text.
    static Result<WorkHours> parse(std::string_view text);
    std::string to_string() const;  // "22:00-07:00", or "all day"
};

// The minute of the day, local time, of a wall-clock time in milliseconds since the epoch.
int local_minute_of_day(int64_t epoch_ms);
// The wall clock now, in milliseconds since the epoch.
int64_t wall_clock_ms();

}  // namespace yafrid
