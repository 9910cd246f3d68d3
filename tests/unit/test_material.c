/*
 * test_material.c — .material parsing, lookup, the albedo(depth) curve, and
 * a plan held to the material file it names.
 */
#include "common/macro.h"
#include "planner/material.h"
#include "planner/plan.h"
#include "tests/harness.h"

#include <stdlib.h>

static const char good[] =
	"# a comment\n"
	"name = test-wood\n"
	"estimated = true\n"
	"cell_area = 1.0   # mm^2\n"
	"pit_diameter = 0.8\n"
	"max_depth = 2\n"
	"plunge_feed = 100\n"
	"spindle_rpm = 10000\n"
	"sample = 0 0.5\n"
	"sample = 1 0.3\n"
	"sample = 1.5 0.3\n"
	"sample = 2 0.25\n"
	"sprite = 1 sprites/one.png\n";

TEST(good_material_parses_with_every_field)
{
	material_t m;
	char err[512];
	int r = material_parse(&m, good, strlen(good), "/etc/x/test.material", err, sizeof err);
	EXPECT_MSG(r == 0, "%s", err);
	EXPECT_STR_EQ(m.name, "test-wood");
	EXPECT(m.estimated);
	EXPECT_NEAR(m.cell_area, 1.0, 0);
	EXPECT_NEAR(m.max_depth, 2, 0);
	EXPECT_INT_EQ(m.n_samples, 4);
	EXPECT_INT_EQ(m.n_sprites, 1);
	EXPECT_STR_EQ(m.sprite_path[0], "/etc/x/sprites/one.png"); /* relative to the file */
}

TEST(each_parse_error_names_file_line_and_key)
{
	static const struct {
		const char *replace, *with, *needle;
	} cases[] = {
		{ "cell_area = 1.0", "cell_area = -1", "t.material:4: cell_area" },
		{ "cell_area = 1.0", "cell_area = abc", "t.material:4: cell_area" },
		{ "cell_area = 1.0", "cell_aera = 1.0", "t.material:4: unknown key \"cell_aera\"" },
		{ "max_depth = 2", "max_depth = 3", "max_depth: 3 mm is deeper than the deepest sample" },
		{ "sample = 1 0.3\n", "sample = 1 0.6\n", "t.material:10: sample: albedo 0.6" },
		{ "sample = 0 0.5", "sample = 0.1 0.5", "t.material:9: sample: the first sample must be at depth 0" },
		{ "sample = 1.5 0.3", "sample = 0.5 0.3", "t.material:11: sample: depths must increase" },
		{ "sample = 2 0.25", "sample = 2", "t.material:12: sample: expected" },
		{ "estimated = true", "estimated = yes", "t.material:3: estimated" },
		{ "name = test-wood", "name = bad name!", "t.material:2: name" },
		{ "plunge_feed = 100\n", "", "plunge_feed: missing" },
		{ "spindle_rpm = 10000", "spindle_rpm = 10000\nspindle_rpm = 1", "t.material:9: spindle_rpm: given twice" },
		{ "cell_area = 1.0", "cell_area = 0.4", "cell_area: 0.4 mm^2 is smaller than a 0.8 mm pit" },
		{ "pit_diameter = 0.8", "pit_diameter 0.8", "t.material:5: expected \"key = value\"" },
		{ "sprite = 1 sprites/one.png", "sprite = 5 x.png", "sprite: depth 5 is deeper than max_depth" },
		{ "spindle_rpm = 10000", "spindle_rpm = 0.4", "t.material:8: spindle_rpm: \"0.4\" must be 0 (not known) or" },
		{ "max_depth = 2", "max_depth = 150", "t.material:6: max_depth: \"150\" must be a number in [0.001, 100]" },
		{ "estimated = true", "\x1b[31m", "t.material:3: expected \"key = value\", got \"\\x1b[31m\"" },
		{ "estimated = true", "\x01\x02 = 1", "t.material:3: unknown key \"\\x01\\x02\"" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(cases); i++) {
		char text[2048], err[512] = "";
		const char *at = strstr(good, cases[i].replace);
		ASSERT(at);
		snprintf(text, sizeof text, "%.*s%s%s", (int)(at - good), good, cases[i].with, at + strlen(cases[i].replace));
		material_t m;
		int r = material_parse(&m, text, strlen(text), "t.material", err, sizeof err);
		EXPECT_MSG(r == -EINVAL, "case %zu: expected -EINVAL, got %d", i, r);
		EXPECT_MSG(strstr(err, cases[i].needle), "case %zu: \"%s\" does not contain \"%s\"", i, err, cases[i].needle);
	}
}

TEST(curve_interpolates_and_inverts_to_the_shallowest_depth)
{
	material_t m;
	char err[512];
	ASSERT_OK(material_parse(&m, good, strlen(good), "t.material", err, sizeof err));
	EXPECT_NEAR(material_albedo_at(&m, 0.5), 0.4, 1e-12);
	EXPECT_NEAR(material_albedo_at(&m, 1.75), 0.275, 1e-12);
	bool clamped;
	EXPECT_NEAR(material_depth_for(&m, 0.4, &clamped), 0.5, 1e-12);
	EXPECT(!clamped);
	/* 0.3 holds from 1 to 1.5 mm: the shallowest depth is chosen */
	EXPECT_NEAR(material_depth_for(&m, 0.3, &clamped), 1.0, 1e-12);
	EXPECT_NEAR(material_depth_for(&m, 0.6, &clamped), 0.0, 0);
	EXPECT(clamped);
	EXPECT_NEAR(material_depth_for(&m, 0.1, &clamped), 2.0, 1e-12);
	EXPECT(clamped);
	for (int i = 1; i <= 100; i++) {
		double d = 1.5 + 0.5 * i / 100.0; /* strictly decreasing part (1.5 itself is the flat run's end) */
		EXPECT_NEAR(material_depth_for(&m, material_albedo_at(&m, d), &clamped), d, 1e-9);
	}
}

TEST(shipped_materials_load_by_name_and_are_marked_estimated)
{
	const char *src = getenv("PITMILL_SOURCE");
	char dir[1024], err[512];
	snprintf(dir, sizeof dir, "%s/etc/materials", src ? src : ".");
	setenv("PITMILL_MATERIALS", dir, 1);
	material_t m;
	ASSERT_OK(material_find(&m, "wood", err, sizeof err));
	EXPECT_STR_EQ(m.name, "wood");
	EXPECT(m.estimated);
	EXPECT_NEAR(m.albedo[0], 0.50, 0.01);
	EXPECT_NEAR(material_albedo_at(&m, m.max_depth), 0.25, 0.02);
	ASSERT_OK(material_find(&m, "polymer", err, sizeof err));
	EXPECT(m.estimated && m.albedo[0] > 0.7);
	EXPECT_INT_EQ(material_find(&m, "unobtainium", err, sizeof err), -ENOENT);
	EXPECT(strstr(err, "unobtainium") && strstr(err, dir));
	EXPECT_INT_EQ(material_find(&m, "/nonexistent/x.material", err, sizeof err), -ENOENT);
	EXPECT(strstr(err, "/nonexistent/x.material"));
}

TEST(a_nul_byte_is_refused_naming_its_line)
{
	/* "max_depth = 2\0junk": the NUL must not quietly end the line */
	char text[sizeof good + 8];
	const char *at = strstr(good, "max_depth = 2\n");
	ASSERT(at);
	size_t head = (size_t)(at - good) + strlen("max_depth = 2");
	memcpy(text, good, head);
	memcpy(text + head, "\0junk", 5);
	memcpy(text + head + 5, good + head, sizeof good - head);
	material_t m;
	char err[512] = "";
	EXPECT_INT_EQ(material_parse(&m, text, sizeof good - 1 + 5, "t.material", err, sizeof err), -EINVAL);
	EXPECT_MSG(strstr(err, "t.material:6: ") && strstr(err, "NUL"), "error: %s", err);
}

/* A plan that names a material found in the search path may not claim more
 * of it than its file: the review's hand-edited plan drilled 35 mm in wood. */
TEST(a_plan_is_held_to_its_material_file)
{
	char path[1024], err[1024] = "";
	snprintf(path, sizeof path, "%s/test-wood.material", harness_tmpdir());
	FILE *f = fopen(path, "w");
	ASSERT(f);
	fputs(good, f);
	fclose(f);
	setenv("PITMILL_MATERIALS", harness_tmpdir(), 1);
	_cleanup_plan_ plan_t plan;
	plan_init(&plan);
	strcpy(plan.material, "test-wood");
	plan.max_depth = 2;
	plan.plunge_feed = 100;
	EXPECT_OK(material_check_plan(&plan, err, sizeof err));
	plan.max_depth = 35;
	EXPECT_INT_EQ(material_check_plan(&plan, err, sizeof err), -EDOM);
	EXPECT_MSG(strstr(err, "max_depth 35") && strstr(err, "at most 2 mm") && strstr(err, path), "error: %s", err);
	plan.max_depth = 1.5; /* shallower than the material allows: fine */
	plan.plunge_feed = 400;
	EXPECT_INT_EQ(material_check_plan(&plan, err, sizeof err), -EDOM);
	EXPECT_MSG(strstr(err, "plunge_feed 400") && strstr(err, "100 mm/min"), "error: %s", err);
	plan.plunge_feed = 100;
	/* a material the search path does not hold: only the plan's figures */
	strcpy(plan.material, "unobtainium");
	plan.max_depth = 35;
	EXPECT_OK(material_check_plan(&plan, err, sizeof err));
	/* one it holds but cannot read is an error, not a pass */
	f = fopen(path, "w");
	ASSERT(f);
	fputs("name = test-wood\n", f);
	fclose(f);
	strcpy(plan.material, "test-wood");
	plan.max_depth = 2;
	EXPECT_INT_EQ(material_check_plan(&plan, err, sizeof err), -EINVAL);
	EXPECT_MSG(strstr(err, "cannot be checked") && strstr(err, "missing"), "error: %s", err);
}
