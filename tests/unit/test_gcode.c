/*
 * test_gcode.c — the program generator: GRBL's line rules and word set,
 * refusal of programs leaving the envelope and of unmanufacturable plans,
 * option checks, what the daemon resumes from (first_pit and the map from
 * pits to the lines that complete them), long hops made at the safe
 * height with their climb in the estimate, the words a controller could
 * misread (M3 S0, F0.0, a peck count LinuxCNC refuses), dwells in pecked
 * pits, the peck back-off inside the envelope, and an order whose travel
 * time is not a time.
 */
#include "common/macro.h"
#include "planner/output/gcode.h"
#include "planner/machine.h"
#include "planner/order/order.h"
#include "tests/harness.h"
#include "tests/synth.h"

#include <ctype.h>
#include <stdlib.h>

static machine_t desktop(void)
{
	machine_t m;
	char err[256];
	if (machine_load(&m, "desktop-mill", err, sizeof err) < 0)
		harness_fail(__FILE__, __LINE__, "%s", err);
	return m;
}

/* desktop-mill with another Z travel, homed at its top, the surface at plate_z */
static machine_t desktop_with_z(double travel_z, double plate_z)
{
	machine_t m = desktop();
	m.travel[2] = m.start[2] = travel_z;
	m.plate_at[2] = plate_z;
	return m;
}

static void line_of(const gcode_program_t *p, size_t i, char *buf, size_t sz)
{
	size_t len;
	const char *s = gcode_program_line(p, i, &len);
	snprintf(buf, sz, "%.*s", (int)len, s);
}

/* A GRBL line is a comment or words from the set pitmill uses. */
static bool grbl_line_ok(const char *s, char *why, size_t whysz)
{
	if (s[0] == '(')
		return s[strlen(s) - 1] == ')' && !strchr(s + 1, '(');
	static const int gcodes[] = { 0, 1, 4, 17, 21, 54, 55, 56, 57, 58, 59, 90, 94 };
	static const int mcodes[] = { 3, 5, 30 };
	for (const char *p = s; *p;) {
		if (*p == ' ') {
			p++;
			continue;
		}
		char letter = *p++;
		char *end;
		double v = strtod(p, &end);
		if (end == p || !strchr("GMNXYZFSP", letter))
			return snprintf(why, whysz, "bad word at '%c%s'", letter, p), false;
		if (letter == 'G' || letter == 'M') {
			const int *set = letter == 'G' ? gcodes : mcodes;
			size_t n = letter == 'G' ? ARRAY_SIZE(gcodes) : ARRAY_SIZE(mcodes);
			bool found = false;
			for (size_t i = 0; i < n; i++)
				found |= v == set[i];
			if (!found)
				return snprintf(why, whysz, "%c%g not allowed", letter, v), false;
		} else if (strchr("XYZ", letter)) {
			const char *dot = strchr(p, '.');
			if (!dot || dot > end || end - dot != 4)
				return snprintf(why, whysz, "%c word without 3 decimals", letter), false;
		}
		p = end;
	}
	return true;
}

TEST(gcode_grbl_lines_short_plain_and_allowed_words)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 60, 60, 2) == 0);
	/* a job name full of bytes GRBL would act on */
	gcode_options_t o;
	gcode_options_init(&o);
	snprintf(o.job, sizeof o.job, "plate?!~(x) \xc3\xa9t\xc3\xa9 %s", "a very long name that goes on and on");
	o.peck = 0.5;
	o.dwell = 0.1;
	o.line_numbers = true;
	machine_t m = desktop();
	_cleanup_gcode_program_ gcode_program_t p = { 0 };
	char err[512];
	int r = gcode_generate(&plan, &m, &o, &p, err, sizeof err);
	EXPECT_MSG(r == 0, "%s", err);
	ASSERT(r == 0);
	EXPECT(p.n_lines > plan.n_pits * 3);
	for (size_t i = 0; i < p.len; i++)
		EXPECT_MSG(!strchr("?!~", p.text[i]) && (unsigned char)p.text[i] < 0x80 && p.text[i] != '\r',
			   "byte %zu is 0x%02x", i, (unsigned char)p.text[i]);
	size_t bad = 0;
	for (size_t i = 0; i < p.n_lines && bad < 5; i++) {
		char line[256], why[128] = "";
		line_of(&p, i, line, sizeof line);
		EXPECT_MSG(strlen(line) <= 80, "line %zu is %zu long", i, strlen(line));
		const char *body = line;
		if (body[0] == 'N') { /* N numbers count 10, 20, ... */
			long n = strtol(body + 1, (char **)&body, 10);
			EXPECT_INT_EQ(n, (long)(i + 1) * 10);
		}
		while (*body == ' ')
			body++;
		if (!grbl_line_ok(body, why, sizeof why)) {
			bad++;
			harness_fail(__FILE__, __LINE__, "line %zu \"%s\": %s", i, line, why);
		}
	}
	EXPECT(strstr(p.text, "G21 G90 G17 G94\n") != NULL);
	EXPECT(strstr(p.text, "M30\n") != NULL);
	EXPECT(p.estimate.total_s > p.estimate.cutting_s && p.estimate.cutting_s > 0);
}

TEST(gcode_refuses_programs_outside_the_envelope)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 130, 130, 4) == 0);
	machine_t m = desktop();
	gcode_options_t o;
	gcode_options_init(&o);
	_cleanup_gcode_program_ gcode_program_t p = { 0 };
	char err[512] = "";
	ASSERT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
	gcode_program_free(&p);

	/* a 100 mm machine cannot reach a 130 mm plate */
	machine_t small = m;
	small.travel[0] = 100;
	small.start[0] = 100;
	int r = gcode_generate(&plan, &small, &o, &p, err, sizeof err);
	EXPECT(r == -EDOM);
	EXPECT_MSG(strstr(err, "X") && strstr(err, "travel"), "error: %s", err);
	/* centred origin with the plate at the corner still fits: same machine positions */
	o.centre_origin = true;
	EXPECT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
	gcode_program_free(&p);
	o.centre_origin = false;
	/* too high a safe height leaves Z */
	o.safe_height = 60;
	r = gcode_generate(&plan, &m, &o, &p, err, sizeof err);
	EXPECT_MSG(r == -EDOM && strstr(err, "Z"), "r=%d %s", r, err);
	o.safe_height = 5;
	/* the plate placed too far right */
	small = m;
	small.plate_at[0] = 120;
	r = gcode_generate(&plan, &small, &o, &p, err, sizeof err);
	EXPECT_MSG(r == -EDOM && strstr(err, "pit"), "r=%d %s", r, err);
}

TEST(gcode_refuses_bad_plans_and_options)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_hex(&plan, 20, 20, 1.3, 1) == 0);
	machine_t m = desktop();
	gcode_options_t o;
	gcode_options_init(&o);
	_cleanup_gcode_program_ gcode_program_t p = { 0 };
	char err[512] = "";
	o.spindle_rpm = 20000;
	EXPECT(gcode_generate(&plan, &m, &o, &p, err, sizeof err) == -EINVAL && strstr(err, "spindle speed"));
	o.spindle_rpm = 0;
	o.spindle = false; /* the daemon drives the VFD: no speed needed, no M3 */
	plan.spindle_rpm = 0;
	EXPECT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
	EXPECT(p.text && !strstr(p.text, "\nM3 ") && !strstr(p.text, "\nM5\n"));
	gcode_program_free(&p);
	plan.plunge_feed = 0;
	EXPECT(gcode_generate(&plan, &m, &o, &p, err, sizeof err) == -EINVAL && strstr(err, "--plunge-feed"));
	o.plunge_feed = 100;
	o.retract = 6;
	EXPECT(gcode_generate(&plan, &m, &o, &p, err, sizeof err) == -EINVAL && strstr(err, "safe height"));
	o.retract = 0.5;
	o.work_offset = 60;
	EXPECT(gcode_generate(&plan, &m, &o, &p, err, sizeof err) == -EINVAL && strstr(err, "G54..G59"));
	o.work_offset = 55;
	o.long_move = -1;
	EXPECT(gcode_generate(&plan, &m, &o, &p, err, sizeof err) == -EINVAL && strstr(err, "long move"));
	o.long_move = 0;
	/* pits too close: not manufacturable, no program */
	plan.pits[1].x = plan.pits[0].x + 0.5;
	plan.pits[1].y = plan.pits[0].y;
	EXPECT(gcode_generate(&plan, &m, &o, &p, err, sizeof err) == -EDOM && strstr(err, "not manufacturable"));
}

/* Reads "X<x> Y<y>" from a line, if it holds both. */
static bool line_xy(const char *line, double *x, double *y)
{
	const char *px = strstr(line, "X"), *py = strstr(line, "Y");
	if (!px || !py)
		return false;
	*x = strtod(px + 1, NULL);
	*y = strtod(py + 1, NULL);
	return true;
}

TEST(gcode_first_pit_and_line_map)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 30, 30, 6) == 0);
	plan.pits[7].depth = 0; /* not drilled: completes with the pit before it */
	machine_t m = desktop();
	for (int dialect = GCODE_GRBL; dialect <= GCODE_MACH3; dialect++) {
		gcode_options_t o;
		gcode_options_init(&o);
		o.dialect = (gcode_dialect_t)dialect;
		o.first_pit = 5;
		_cleanup_gcode_program_ gcode_program_t p = { 0 };
		char err[512] = "";
		ASSERT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
		EXPECT_INT_EQ(p.n_pits, plan.n_pits);
		for (size_t i = 0; i < 5; i++)
			EXPECT(p.pit_line[i] == GCODE_NO_LINE);
		/* the preamble then the safe height, before any pit */
		char line[256];
		size_t first = p.pit_line[5];
		bool safe_seen = false;
		for (size_t i = 0; i < first; i++) {
			line_of(&p, i, line, sizeof line);
			safe_seen |= !strcmp(line, "G0 Z5.000");
		}
		EXPECT(safe_seen);
		EXPECT(p.pit_line[7] == p.pit_line[6]);
		for (size_t k = 5; k < plan.n_pits; k++) {
			if (k == 7)
				continue;
			EXPECT(k == 5 || p.pit_line[k] > p.pit_line[k - 1]);
			line_of(&p, p.pit_line[k], line, sizeof line);
			double x = NAN, y = NAN;
			if (dialect == GCODE_GRBL) {
				/* the completing line is the retract; the pit's XY is the last G0 X.. before it */
				EXPECT_STR_EQ(line, "G0 Z0.500");
				for (size_t i = p.pit_line[k]; i-- > 0;) {
					line_of(&p, i, line, sizeof line);
					if (line_xy(line, &x, &y))
						break;
				}
			} else
				EXPECT(line_xy(line, &x, &y));
			EXPECT_NEAR(x, plan.pits[k].x, 5e-4);
			EXPECT_NEAR(y, plan.pits[k].y, 5e-4);
		}
		/* the pits before first_pit are not in the program */
		char needle[64];
		snprintf(needle, sizeof needle, "X%.3f Y%.3f", plan.pits[0].x, plan.pits[0].y);
		EXPECT(!strstr(p.text, needle));
		/* lines in memory are the file */
		char path[512];
		snprintf(path, sizeof path, "%s/out.nc", harness_tmpdir());
		ASSERT_OK(gcode_program_write(&p, path));
		FILE *f = fopen(path, "r");
		ASSERT(f);
		char buf[256];
		for (size_t i = 0; i < p.n_lines && fgets(buf, sizeof buf, f); i++) {
			buf[strcspn(buf, "\n")] = 0;
			line_of(&p, i, line, sizeof line);
			EXPECT_STR_EQ(buf, line);
		}
		fclose(f);
	}
}

TEST(gcode_estimate_matches_reparsed_file)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 30, 30, 8) == 0);
	machine_t m = desktop();
	double totals[3];
	for (int dialect = GCODE_GRBL; dialect <= GCODE_MACH3; dialect++) {
		gcode_options_t o;
		gcode_options_init(&o);
		o.dialect = (gcode_dialect_t)dialect;
		o.peck = 0.6;
		_cleanup_gcode_program_ gcode_program_t p = { 0 };
		char err[512] = "";
		ASSERT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
		estimate_t e;
		ASSERT_OK(estimate_gcode(&m, p.text, p.len, p.start, &e, err, sizeof err));
		EXPECT_NEAR(e.total_s, p.estimate.total_s, 1e-9);
		totals[dialect] = e.total_s;
	}
	/* the three dialects drill the same moves */
	EXPECT_NEAR(totals[GCODE_LINUXCNC], totals[GCODE_GRBL], 1e-6);
	EXPECT_NEAR(totals[GCODE_MACH3], totals[GCODE_GRBL], 1e-6);
}

TEST(gcode_compare_pitmill_beats_the_paper_by_40_percent)
{
	/* the plate: 10,000 pits of 0.8 mm on 130 x 130 mm, wood, desktop-mill */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 130, 130, 12) == 0);
	EXPECT(plan.n_pits >= 9500 && plan.n_pits <= 10500);
	machine_t m = desktop();
	gcode_options_t o;
	gcode_options_init(&o);
	order_options_t order;
	order_options_init(&order);
	order.budget_s = 0;
	order.max_kicks = 5000;
	gcode_comparison_t c;
	char err[512] = "";
	ASSERT_OK(gcode_compare(&plan, &m, &o, &order, &c, err, sizeof err));
	EXPECT(c.reordered);
	EXPECT_LE(c.pitmill.total_s, 0.6 * c.paper.total_s);
	EXPECT_LE(c.pitmill.travel_s, c.paper.travel_s);
	EXPECT_LE(c.floor.total_s, c.pitmill.cutting_s);
	EXPECT(c.floor.total_s > 0);
	/* the naive and paper rows drill the same pits with the same retracts */
	EXPECT_NEAR(c.naive.retract_s, c.paper.retract_s, 1e-6 * c.paper.retract_s);
}

/* Hops between consecutive drilled pits longer than `limit`. */
static size_t long_hops(const plan_t *plan, double limit)
{
	size_t n = 0;
	const pit_t *prev = NULL;
	for (size_t i = 0; i < plan->n_pits; i++) {
		const pit_t *p = &plan->pits[i];
		if (p->depth < GCODE_MIN_DEPTH)
			continue;
		n += prev && hypot(p->x - prev->x, p->y - prev->y) > limit;
		prev = p;
	}
	return n;
}

TEST(gcode_long_hops_rise_to_safe_height_and_cost_their_climb)
{
	/* the placement's own order, which jumps now and then */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 40, 40, 5) == 0);
	plan.pits[3].depth = 0; /* skipped: the hop is measured from the pit drilled before */
	machine_t m = desktop();
	const double limit = 2.5;
	size_t expected = long_hops(&plan, limit);
	EXPECT_MSG(expected >= 10, "%zu long hops", expected);
	double total[3];
	for (int dialect = GCODE_GRBL; dialect <= GCODE_MACH3; dialect++) {
		gcode_options_t o;
		gcode_options_init(&o);
		o.dialect = (gcode_dialect_t)dialect;
		o.peck = dialect == GCODE_MACH3 ? 0.3 : 0;
		_cleanup_gcode_program_ gcode_program_t off = { 0 }, on = { 0 };
		char err[512] = "";
		ASSERT_OK(gcode_generate(&plan, &m, &o, &off, err, sizeof err));
		o.long_move = limit;
		ASSERT_OK(gcode_generate(&plan, &m, &o, &on, err, sizeof err));
		motion_t mo = { 0 };
		ASSERT_OK(estimate_parse_gcode(on.text, on.len, on.start, &mo, err, sizeof err));
		/* every rapid across more than the limit is at the safe height, and
		 * the only other one up there is the lead-in from the start */
		size_t high = 0, long_low = 0;
		double pos[3] = { on.start[0], on.start[1], on.start[2] };
		for (size_t i = 0; i < mo.n; i++) {
			const move_t *mv = &mo.moves[i];
			if (mv->kind == MOVE_DWELL)
				continue;
			double hop = hypot(mv->to[0] - pos[0], mv->to[1] - pos[1]);
			bool up = MIN(pos[2], mv->to[2]) >= o.safe_height - 1e-9;
			if (hop > 1e-9) {
				high += up;
				long_low += hop > limit && !up;
			}
			memcpy(pos, mv->to, sizeof pos);
		}
		motion_free(&mo);
		EXPECT_INT_EQ(long_low, 0);
		EXPECT_INT_EQ(high, expected + 1);
		/* the climb is in the estimate: at least up and down at the Z rate */
		double climb = 2 * (o.safe_height - o.retract) / (m.max_rate[2] / 60.0);
		EXPECT_MSG(on.estimate.retract_s - off.estimate.retract_s >= (double)expected * climb,
			   "%s: %.3f s more retract for %zu climbs of at least %.3f s", gcode_dialect_to_string(o.dialect),
			   on.estimate.retract_s - off.estimate.retract_s, expected, climb);
		EXPECT(on.estimate.total_s > off.estimate.total_s);
		estimate_t e;
		ASSERT_OK(estimate_gcode(&m, on.text, on.len, on.start, &e, err, sizeof err));
		EXPECT_NEAR(e.total_s, on.estimate.total_s, 1e-9);
		total[dialect] = e.total_s;
		/* a limit longer than every hop changes nothing */
		_cleanup_gcode_program_ gcode_program_t far = { 0 };
		o.long_move = 1000;
		ASSERT_OK(gcode_generate(&plan, &m, &o, &far, err, sizeof err));
		EXPECT(far.len == off.len && !memcmp(far.text, off.text, off.len));
	}
	/* the dialects still drill the same moves */
	EXPECT_NEAR(total[GCODE_LINUXCNC], total[GCODE_GRBL], 1e-6);
	(void)total[GCODE_MACH3]; /* pecks: a different program */
}

TEST(gcode_never_commands_a_stopped_spindle)
{
	/* grbl-default's spindle range starts at 0 rpm: 0.4 rpm would be M3 S0 */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_hex(&plan, 10, 10, 1.3, 1) == 0);
	machine_t m;
	machine_init_grbl_default(&m);
	gcode_options_t o;
	gcode_options_init(&o);
	_cleanup_gcode_program_ gcode_program_t p = { 0 };
	char err[512] = "";
	plan.spindle_rpm = 0.4;
	EXPECT_INT_EQ(gcode_generate(&plan, &m, &o, &p, err, sizeof err), -EINVAL);
	EXPECT_MSG(strstr(err, "M3 S0") && strstr(err, "material spindle_rpm"), "error: %s", err);
	EXPECT(!p.text);
	plan.spindle_rpm = 1; /* the least that is a speed */
	int r = gcode_generate(&plan, &m, &o, &p, err, sizeof err);
	EXPECT_MSG(r == 0, "%s", err);
	ASSERT(r == 0);
	EXPECT(strstr(p.text, "\nM3 S1\n"));
	gcode_program_free(&p);
	/* above the machine's own minimum */
	m.spindle_min = 1000;
	m.spindle_max = 10000;
	o.spindle_rpm = 999.6;
	EXPECT_INT_EQ(gcode_generate(&plan, &m, &o, &p, err, sizeof err), -EINVAL);
	EXPECT_MSG(strstr(err, "--spindle-rpm") && strstr(err, "1000..10000"), "error: %s", err);
	o.spindle_rpm = 1000.4;
	ASSERT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
	EXPECT(strstr(p.text, "\nM3 S1000\n"));
}

TEST(gcode_slow_feed_prints_as_itself_in_every_dialect)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_hex(&plan, 8, 8, 1.3, 2) == 0);
	plan.plunge_feed = 0.04;
	machine_t m = desktop();
	for (int dialect = GCODE_GRBL; dialect <= GCODE_MACH3; dialect++) {
		gcode_options_t o;
		gcode_options_init(&o);
		o.dialect = (gcode_dialect_t)dialect;
		_cleanup_gcode_program_ gcode_program_t p = { 0 };
		char err[512] = "";
		int r = gcode_generate(&plan, &m, &o, &p, err, sizeof err);
		EXPECT_MSG(r == 0, "%s: %s", gcode_dialect_to_string(o.dialect), err);
		if (r)
			continue;
		EXPECT(strstr(p.text, " F0.04\n") && !strstr(p.text, "F0.0\n"));
		/* at 0.04 mm/min the cutting alone is depth + R gap over the feed */
		EXPECT(isfinite(p.estimate.total_s) && p.estimate.cutting_s > plan.pits[0].depth / (0.04 / 60));
	}
	/* the usual feed keeps its usual word */
	plan.plunge_feed = 150;
	gcode_options_t o;
	gcode_options_init(&o);
	_cleanup_gcode_program_ gcode_program_t p = { 0 };
	char err[512] = "";
	ASSERT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
	EXPECT(strstr(p.text, " F150.0\n"));
}

TEST(gcode_refuses_a_peck_too_small_naming_the_option)
{
	/* a 99.5 mm pit pecked by 0.01 mm from an R plane 1 mm up: 10050 pecks */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_hex(&plan, 8, 8, 1.3, 3) == 0);
	plan.max_depth = 100;
	plan.pits[0].depth = 99.5;
	machine_t m = desktop_with_z(300, 150);
	for (int dialect = GCODE_GRBL; dialect <= GCODE_LINUXCNC; dialect++) {
		gcode_options_t o;
		gcode_options_init(&o);
		o.dialect = (gcode_dialect_t)dialect;
		o.retract = 1;
		o.peck = 0.01;
		_cleanup_gcode_program_ gcode_program_t p = { 0 };
		char err[512] = "";
		EXPECT_INT_EQ(gcode_generate(&plan, &m, &o, &p, err, sizeof err), -EINVAL);
		EXPECT_MSG(strstr(err, "--peck 0.01") && strstr(err, "10050 pecks") && !strstr(err, "line "),
			   "%s: %s", gcode_dialect_to_string(o.dialect), err);
		o.peck = 0.011; /* 9137 pecks: drilled */
		EXPECT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
	}
}

TEST(gcode_pecked_pits_dwell_in_every_dialect)
{
	/* G83 takes no P: linuxcnc and mach3 spell such a pit out, and every
	 * dialect dwells at the bottom of every pit, the same moves as GRBL */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 20, 20, 9) == 0);
	machine_t m = desktop();
	size_t drilled = 0, pecked = 0;
	for (size_t i = 0; i < plan.n_pits; i++) {
		drilled += plan.pits[i].depth >= GCODE_MIN_DEPTH;
		pecked += plan.pits[i].depth > 0.6;
	}
	EXPECT(pecked > 10 && pecked < drilled);
	double total[3];
	for (int dialect = GCODE_GRBL; dialect <= GCODE_MACH3; dialect++) {
		gcode_options_t o;
		gcode_options_init(&o);
		o.dialect = (gcode_dialect_t)dialect;
		o.peck = 0.6;
		o.dwell = 0.25;
		_cleanup_gcode_program_ gcode_program_t p = { 0 };
		char err[512] = "";
		ASSERT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
		EXPECT_NEAR(p.estimate.dwell_s, drilled * o.dwell + m.spindle_spinup, 1e-9);
		EXPECT(!strstr(p.text, "G83") && !strstr(p.text, "G82") == (dialect == GCODE_GRBL));
		total[dialect] = p.estimate.total_s;
	}
	EXPECT_NEAR(total[GCODE_LINUXCNC], total[GCODE_GRBL], 1e-6);
	EXPECT_NEAR(total[GCODE_MACH3], total[GCODE_GRBL], 1e-6);
}

TEST(gcode_peck_back_off_stays_inside_the_envelope)
{
	/* Z may rise 0.5 mm above the surface; a 0.05 mm peck from R 0.3 backs
	 * off to 0.3 - 0.05 + 0.254 = 0.504 mm */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_hex(&plan, 8, 8, 1.3, 4) == 0);
	machine_t m = desktop_with_z(40.5, 40);
	for (int dialect = GCODE_GRBL; dialect <= GCODE_MACH3; dialect++) {
		gcode_options_t o;
		gcode_options_init(&o);
		o.dialect = (gcode_dialect_t)dialect;
		o.retract = 0.3;
		o.safe_height = 0.5;
		_cleanup_gcode_program_ gcode_program_t p = { 0 };
		char err[512] = "";
		EXPECT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
		gcode_program_free(&p);
		o.peck = 0.05;
		EXPECT_INT_EQ(gcode_generate(&plan, &m, &o, &p, err, sizeof err), -EDOM);
		EXPECT_MSG(strstr(err, "back-off") && strstr(err, "Z0.504"), "%s: %s", gcode_dialect_to_string(o.dialect),
			   err);
		o.peck = 0.06; /* backs off to 0.494: inside */
		EXPECT_OK(gcode_generate(&plan, &m, &o, &p, err, sizeof err));
	}
}

TEST(order_names_a_travel_time_that_is_not_a_time)
{
	/* a profile made in memory with an acceleration no file may hold: the
	 * report's travel time overflows, which must be said, not turned into
	 * a failure to write the metrics */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_hex(&plan, 10, 10, 1.3, 5) == 0);
	machine_t m = desktop();
	m.accel[0] = m.accel[1] = 1e-320;
	order_options_t o;
	order_options_init(&o);
	order_options_for_machine(&o, &m);
	o.method = ORDER_SERPENTINE;
	char err[256] = "";
	EXPECT_INT_EQ(order_plan(&plan, &o, NULL, err, sizeof err), -ERANGE);
	EXPECT_MSG(strstr(err, "not a time") && strstr(err, "desktop-mill"), "error: %s", err);
}
