// Strict number parsing: the whole text is the number, in bounds, finite; errors name the field.
#include "util/parse.h"

#include <gtest/gtest.h>

namespace yafrid {
namespace {

TEST(ParseTest, IntegersMustBeWholeAndInBounds) {
    EXPECT_EQ(*parse_integer("42", "n", 0, 100), 42);
    EXPECT_EQ(*parse_integer("-7", "n", -10, 10), -7);
    for (const char* bad : {"", " 1", "1 ", "1.0", "0x10", "12a", "+", "-", "1e3"}) {
        auto r = parse_integer(bad, "unit id", 0, 1000);
        ASSERT_FALSE(r.ok()) << bad;
        EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
        EXPECT_NE(r.error().message.find("unit id: expected an integer"), std::string::npos)
            << r.error().message;
    }
    for (const char* out : {"101", "-1", "99999999999999999999999"}) {
        auto r = parse_integer(out, "wait", 0, 100);
        ASSERT_FALSE(r.ok()) << out;
        EXPECT_NE(r.error().message.find("wait: must be between 0 and 100"), std::string::npos)
            << r.error().message;
    }
}

TEST(ParseTest, NumbersMustBeFiniteAndInBounds) {
    EXPECT_DOUBLE_EQ(*parse_number("1.25", "s", 0, 10), 1.25);
    EXPECT_DOUBLE_EQ(*parse_number("2e-3", "s", 0, 10), 0.002);
    for (const char* bad : {"nan", "NaN", "inf", "-inf", "", "1,5", "0x1p3", "3s", "1e999"}) {
        auto r = parse_number(bad, "header X-Render-Seconds", 0, 1e7);
        ASSERT_FALSE(r.ok()) << bad;
        EXPECT_NE(r.error().message.find("header X-Render-Seconds"), std::string::npos);
    }
    EXPECT_FALSE(parse_number("-0.5", "s", 0, 10).ok());
    EXPECT_FALSE(parse_number("10.5", "s", 0, 10).ok());
    // A long hostile text is cut in the message.
    auto r = parse_number(std::string(10000, '9') + "x", "s", 0, 1);
    ASSERT_FALSE(r.ok());
    EXPECT_LT(r.error().message.size(), 200u);
}

}  // namespace
TEST(ParseTest, DurationsAreSecondsOrHoursMinutesSeconds) {
    EXPECT_DOUBLE_EQ(*parse_duration("90", "--deadline"), 90.0);
    EXPECT_DOUBLE_EQ(*parse_duration("2.5", "--deadline"), 2.5);
    EXPECT_DOUBLE_EQ(*parse_duration("90s", "--deadline"), 90.0);
    EXPECT_DOUBLE_EQ(*parse_duration("5m", "--deadline"), 300.0);
    EXPECT_DOUBLE_EQ(*parse_duration("1h30m", "--deadline"), 5400.0);
    EXPECT_DOUBLE_EQ(*parse_duration("1h0m10s", "--deadline"), 3610.0);
    for (const char* bad :
         {"", "m", "5x", "1m1h", "5m5m", "-5s", "1e400s", "nan", "2y", "10000h"}) {
        auto r = parse_duration(bad, "--deadline");
        ASSERT_FALSE(r.ok()) << bad;
        EXPECT_NE(r.error().message.find("--deadline"), std::string::npos) << r.error().message;
    }
}

TEST(ParseTest, JsonNestingDepthCountsBracketsOutsideStrings) {
    EXPECT_EQ(json_nesting_depth(""), 0);
    EXPECT_EQ(json_nesting_depth("42"), 0);
    EXPECT_EQ(json_nesting_depth(R"({"a": [1, {"b": []}]})"), 4);
    EXPECT_EQ(json_nesting_depth(R"({"a": "[[[[{{{{"})"), 1);
    EXPECT_EQ(json_nesting_depth(R"({"a": "\"[[[", "b": [[]]})"), 3);  // an escaped quote
    EXPECT_EQ(json_nesting_depth(R"(["\\", [[]]])"), 3);               // an escaped backslash
    EXPECT_EQ(json_nesting_depth(std::string(20000, '[')), 20000);     // unclosed: still counted
    EXPECT_EQ(json_nesting_depth("]]][[]"), 2);  // stray closers do not go below zero
}

// A provider's error text reaches a client's terminal: no escape sequence may pass.
TEST(TerminalSafeTest, ControlCharactersAreShownNotObeyed) {
    EXPECT_EQ(terminal_safe("plain text, ünïcode ✓"), "plain text, ünïcode ✓");
    EXPECT_EQ(terminal_safe("\x1b[2J\x1b]0;owned\x07"), "\\x1b[2J\\x1b]0;owned\\x07");
    EXPECT_EQ(terminal_safe("a\nb\rc\td\x7f"), "a\\x0ab\\x0dc\\x09d\\x7f");
    EXPECT_EQ(terminal_safe("\xc2\x9b"
                            "31m"),
              "\\x9b31m");  // C1 CSI in UTF-8
    EXPECT_EQ(terminal_safe(std::string("nul\0end", 7)), "nul\\x00end");
}

}  // namespace yafrid
