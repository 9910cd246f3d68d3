/*
 * test_parse.c — the shared number parsers (common/parse.h): what they take,
 * what they refuse and how they tell "not a number" from "out of range".
 */
#include "common/parse.h"
#include "tests/harness.h"

#include <errno.h>
#include <stdint.h>

TEST(real_in_bounds)
{
	double v = 0;
	EXPECT_OK(parse_real("2.5", 0, 10, &v));
	EXPECT_NEAR(v, 2.5, 0);
	EXPECT_OK(parse_real("1e-3", 1e-3, 1, &v));
	EXPECT_NEAR(v, 1e-3, 0);
	EXPECT_OK(parse_real("-4", -5, 5, &v));
	EXPECT_NEAR(v, -4, 0);
}

TEST(real_refused)
{
	double v = 7;
	EXPECT_INT_EQ(parse_real("", 0, 10, &v), -EINVAL);
	EXPECT_INT_EQ(parse_real("5x", 0, 10, &v), -EINVAL);
	EXPECT_INT_EQ(parse_real("five", 0, 10, &v), -EINVAL);
	EXPECT_INT_EQ(parse_real("10.5", 0, 10, &v), -ERANGE);
	EXPECT_INT_EQ(parse_real("-0.1", 0, 10, &v), -ERANGE);
	EXPECT_INT_EQ(parse_real("nan", -1e9, 1e9, &v), -ERANGE);
	EXPECT_INT_EQ(parse_real("inf", -1e9, 1e9, &v), -ERANGE);
	EXPECT_INT_EQ(parse_real("1e999", 0, 1e308, &v), -ERANGE);
	EXPECT_NEAR(v, 7, 0); /* a refused value leaves the output alone */
}

TEST(unsigned_in_bounds)
{
	uint64_t v = 0;
	EXPECT_OK(parse_unsigned("115200", 10, 1, UINT32_MAX, &v));
	EXPECT(v == 115200);
	EXPECT_OK(parse_unsigned("0x00FF", 0, 1, 0xFFFF, &v));
	EXPECT(v == 0xFF);
	EXPECT_OK(parse_unsigned("9007199254740992", 10, 0, 1ull << 53, &v));
	EXPECT(v == 1ull << 53);
}

TEST(unsigned_refused)
{
	uint64_t v = 7;
	EXPECT_INT_EQ(parse_unsigned("", 10, 0, 100, &v), -EINVAL);
	EXPECT_INT_EQ(parse_unsigned("-1", 10, 0, UINT64_MAX, &v), -EINVAL);
	EXPECT_INT_EQ(parse_unsigned("+1", 10, 0, 100, &v), -EINVAL);
	EXPECT_INT_EQ(parse_unsigned(" 1", 10, 0, 100, &v), -EINVAL);
	EXPECT_INT_EQ(parse_unsigned("3.0", 10, 0, 100, &v), -EINVAL);
	EXPECT_INT_EQ(parse_unsigned("0x10", 10, 0, 100, &v), -EINVAL);
	EXPECT_INT_EQ(parse_unsigned("0x", 0, 0, 100, &v), -EINVAL);
	EXPECT_INT_EQ(parse_unsigned("0", 10, 1, 5, &v), -ERANGE);
	EXPECT_INT_EQ(parse_unsigned("6", 10, 1, 5, &v), -ERANGE);
	EXPECT_INT_EQ(parse_unsigned("0x10000", 0, 0, 0xFFFF, &v), -ERANGE);
	EXPECT_INT_EQ(parse_unsigned("99999999999999999999", 10, 0, UINT64_MAX, &v), -ERANGE);
	EXPECT(v == 7);
}

TEST(boolean_words)
{
	static const char *const yes[] = { "yes", "true", "on", "1", "YES", "On" }, *const no[] = { "no", "false", "off", "0", "Off" };
	for (size_t i = 0; i < sizeof yes / sizeof *yes; i++) {
		bool v = false;
		EXPECT_OK(parse_boolean(yes[i], &v));
		EXPECT_MSG(v, "'%s' should be true", yes[i]);
	}
	for (size_t i = 0; i < sizeof no / sizeof *no; i++) {
		bool v = true;
		EXPECT_OK(parse_boolean(no[i], &v));
		EXPECT_MSG(!v, "'%s' should be false", no[i]);
	}
	bool v = true;
	EXPECT_INT_EQ(parse_boolean("", &v), -EINVAL);
	EXPECT_INT_EQ(parse_boolean("2", &v), -EINVAL);
	EXPECT_INT_EQ(parse_boolean("yess", &v), -EINVAL);
	EXPECT(v);
}
