/*
 * test_estimate.c — the time model against motion worked out by hand
 * (single moves, triangle and trapezoid profiles, a reversal, a corner at
 * GRBL's junction speed, axis limits), the interpreter's expansion of canned
 * cycles, its refusals, and machine profiles and GRBL `$$` dumps.
 */
#include "common/macro.h"
#include "planner/output/estimate.h"
#include "planner/machine.h"
#include "tests/harness.h"

#include <stdlib.h>

/* 10 mm/s and 100 mm/s² on every axis, $11 = 0.01 mm */
static machine_t test_machine(void)
{
	machine_t m;
	machine_init_grbl_default(&m);
	for (int a = 0; a < 3; a++) {
		m.max_rate[a] = 600;
		m.accel[a] = 100;
	}
	m.junction_deviation = 0.01;
	return m;
}

static estimate_t run(const machine_t *m, const char *program)
{
	estimate_t e = { .total_s = NAN };
	char err[256] = "";
	int r = estimate_gcode(m, program, strlen(program), (const double[3]){ 0, 0, 0 }, &e, err, sizeof err);
	EXPECT_MSG(r == 0, "estimate of \"%s\" failed: %s", program, err);
	return e;
}

/* Hand formula for one move from rest to rest with cruise v, acceleration a. */
static double rest_to_rest(double d, double v, double a)
{
	return d >= v * v / a ? d / v + v / a : 2 * sqrt(d / a);
}

TEST(estimate_trapezoid_single_move)
{
	machine_t m = test_machine();
	/* accelerate 0.5 mm, cruise 9 mm at 10 mm/s, decelerate 0.5 mm */
	estimate_t e = run(&m, "G0 X10\n");
	EXPECT_NEAR(e.total_s, 0.1 + 0.9 + 0.1, 1e-6);
	EXPECT_NEAR(e.travel_s, e.total_s, 1e-12);
	EXPECT_NEAR(e.travel_mm, 10, 1e-9);
	/* a feed below the axis rate: 5 mm/s */
	e = run(&m, "G1 X10 F300\n");
	EXPECT_NEAR(e.total_s, 10.0 / 5 + 5.0 / 100, 1e-6);
	EXPECT_NEAR(e.cutting_s, e.total_s, 1e-12);
}

TEST(estimate_triangle_profile)
{
	machine_t m = test_machine();
	/* 0.5 mm never reaches 10 mm/s (that needs 1 mm): peak at the middle */
	estimate_t e = run(&m, "G0 X0.5\n");
	EXPECT_NEAR(e.total_s, 2 * sqrt(0.25 / 100 * 2) , 1e-6);
	EXPECT_NEAR(e.total_s, 0.1414213562, 1e-6);
	EXPECT_NEAR(estimate_rapid_time(&m, (const double[3]){ 0.5, 0, 0 }), e.total_s, 1e-9);
}

TEST(estimate_reversal_stops)
{
	machine_t m = test_machine();
	/* out and back: two full moves, the machine stops in between */
	estimate_t e = run(&m, "G0 X10\nG0 X0\n");
	EXPECT_NEAR(e.total_s, 2 * 1.1, 1e-6);
	/* a straight line split in two is one move */
	e = run(&m, "G0 X5\nG0 X10\n");
	EXPECT_NEAR(e.total_s, 1.1, 1e-6);
	/* a vertical plunge and retract: cutting then retract, full stop between */
	e = run(&m, "G1 Z-1 F60\nG0 Z1\n");
	EXPECT_NEAR(e.cutting_s, rest_to_rest(1, 1, 100), 1e-6);
	EXPECT_NEAR(e.retract_s, rest_to_rest(2, 10, 100), 1e-6);
}

TEST(estimate_junction_deviation_corner)
{
	machine_t m = test_machine();
	/* 90° corner: GRBL's v² = a_j · δ · sin(θ/2) / (1 − sin(θ/2)), with a_j
	 * the acceleration along (u2 − u1), here 100·√2. */
	double s = sqrt(0.5), vj2 = 100 * sqrt(2) * 0.01 * s / (1 - s), vj = sqrt(vj2);
	double v = 10, a = 100;
	double leg = (v / a) + (v - vj) / a + (10 - v * v / (2 * a) - (v * v - vj2) / (2 * a)) / v;
	estimate_t e = run(&m, "G0 X10\nG0 X10 Y10\n");
	EXPECT_NEAR(e.total_s, 2 * leg, 1e-6);
	EXPECT(e.total_s < 2 * 1.1 - 0.01); /* faster than stopping at the corner */
}

TEST(estimate_axis_limits_the_vector)
{
	machine_t m = test_machine();
	m.max_rate[2] = 300; /* 5 mm/s */
	m.accel[2] = 50;
	/* at 45° between X and Z the slower Z bounds the vector: 5/cos45 and 50/cos45 */
	double d = sqrt(200), v = 5 * sqrt(2), a = 50 * sqrt(2);
	estimate_t e = run(&m, "G0 X10 Z10\n");
	EXPECT_NEAR(e.total_s, d / v + v / a, 1e-6);
	/* in XY at 45° both axes run at their limit: the vector is √2 faster */
	e = run(&m, "G0 X10 Y10\n");
	EXPECT_NEAR(e.total_s, rest_to_rest(sqrt(200), 10 * sqrt(2), 100 * sqrt(2)), 1e-6);
}

TEST(estimate_dwell_and_units)
{
	machine_t m = test_machine();
	estimate_t e = run(&m, "G4 P2.5\nG20\nG0 X0.3937007874\n");
	EXPECT_NEAR(e.dwell_s, 2.5, 1e-12);
	EXPECT_NEAR(e.travel_s, 1.1, 1e-6);
	EXPECT_NEAR(e.total_s, 3.6, 1e-6);
}

TEST(estimate_canned_cycles_expand_like_plain_moves)
{
	machine_t m = test_machine();
	static const struct { const char *cycle, *plain; } cases[] = {
		{ "G0 Z5\nG99 G81 X3 Y4 Z-1 R0.5 F120\n",
		  "G0 Z5\nG0 X3 Y4\nG0 Z0.5\nG1 Z-1 F120\nG0 Z0.5\n" },
		{ "G0 Z5\nG98 G82 X3 Y4 Z-1 R0.5 P0.25 F120\n",
		  "G0 Z5\nG0 X3 Y4\nG0 Z0.5\nG1 Z-1 F120\nG4 P0.25\nG0 Z5\n" },
		/* pecks of 0.4 from R = 0.5 to -1: feed to 0.1, -0.3, -0.7, then -1,
		 * out to R and back down to 0.254 above each level */
		{ "G0 Z5\nG99 G83 X3 Y4 Z-1 R0.5 Q0.4 F120\n",
		  "G0 Z5\nG0 X3 Y4\nG0 Z0.5\nG1 Z0.1 F120\nG0 Z0.5\nG0 Z0.354\nG1 Z-0.3\nG0 Z0.5\n"
		  "G0 Z-0.046\nG1 Z-0.7\nG0 Z0.5\nG0 Z-0.446\nG1 Z-1\nG0 Z0.5\n" },
		/* sticky cycle: a second hole from X Y Z words alone */
		{ "G0 Z5\nG99 G81 X3 Y4 Z-1 R0.5 F120\nX6 Y4 Z-0.5\nG80\n",
		  "G0 Z5\nG0 X3 Y4\nG0 Z0.5\nG1 Z-1 F120\nG0 Z0.5\nG0 X6 Y4\nG1 Z-0.5\nG0 Z0.5\n" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(cases); i++) {
		estimate_t a = run(&m, cases[i].cycle), b = run(&m, cases[i].plain);
		EXPECT_MSG(fabs(a.total_s - b.total_s) < 1e-9 && fabs(a.cutting_s - b.cutting_s) < 1e-9 &&
			   fabs(a.dwell_s - b.dwell_s) < 1e-12,
			   "case %zu: cycle %.9f s (cut %.9f) vs plain %.9f s (cut %.9f)", i, a.total_s, a.cutting_s,
			   b.total_s, b.cutting_s);
	}
}

TEST(estimate_carries_r_to_further_holes_of_one_cycle)
{
	/* as rs274ngc does: R is needed where a cycle starts, not on every hole */
	machine_t m = test_machine();
	estimate_t one = run(&m, "G0 Z5\nG99 G81 X1 Y1 Z-1 R1 F60\n");
	estimate_t two = run(&m, "G0 Z5\nG99 G81 X1 Y1 Z-1 R1 F60\nX1 Y2 Z-1\n");
	EXPECT(two.cutting_s > one.cutting_s + 1.9); /* the second hole: 2 mm more at 1 mm/s */
}

TEST(estimate_refuses_unsupported_words_by_line)
{
	static const struct { const char *program, *needle; } cases[] = {
		{ "G0 X1\nG2 X1 Y1 I1 J0\n", "line 2: word 'I'" },
		{ "G0 X1\nG3 X1 Y1\n", "line 2: G3" },
		{ "G28\n", "G28" },
		{ "G1 X5\n", "no feed rate" },
		{ "G0 X1 A5\n", "word 'A'" },
		{ "M98 P1\n", "M98" },
		{ "G91\nG81 X1 Y1 Z-1 R1 F100\n", "G91" },
		{ "G83 X1 Y1 Z-1 R1 F100\n", "Q" },
		{ "G81 X1 Y1 Z2 R1 F100\n", "below the bottom" },
		{ "G0 X1 (open comment\n", "unclosed" },
		{ "G0 Z5\nG81 X1 Y1 Z-1 F100\n", "line 2: G81 starts a cycle with no R" },
		{ "G99 G81 X1 Y1 Z-1 R1 F100\nG82 X2 Y2 P1\n", "line 2: G82 starts a cycle with no R" },
		{ "G0 X1 \x01\x02\n", "line 1: unexpected '\\x01'" },
		{ "G0 X1 \xc3\xa9\n", "line 1: unexpected '\\xc3'" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(cases); i++) {
		machine_t m = test_machine();
		estimate_t e;
		char err[256] = "";
		int r = estimate_gcode(&m, cases[i].program, strlen(cases[i].program), (const double[3]){ 0, 0, 0 }, &e,
				       err, sizeof err);
		EXPECT_MSG(r == -EINVAL && strstr(err, cases[i].needle), "case %zu: r=%d err \"%s\", wanted \"%s\"", i,
			   r, err, cases[i].needle);
	}
}

TEST(machine_profiles_load_and_errors_name_file_line_key)
{
	machine_t m;
	char err[512] = "";
	ASSERT_OK(machine_load(&m, "desktop-mill", err, sizeof err));
	EXPECT_STR_EQ(m.name, "desktop-mill");
	EXPECT_NEAR(m.travel[0], 225, 1e-12);
	EXPECT_NEAR(m.travel[1], 146, 1e-12);
	EXPECT(m.spindle_max > m.spindle_min);
	ASSERT_OK(machine_load(&m, "grbl-default", err, sizeof err));
	EXPECT_NEAR(m.max_rate[0], 500, 1e-12);
	EXPECT_NEAR(m.accel[2], 10, 1e-12);
	EXPECT_NEAR(m.junction_deviation, 0.010, 1e-12);

	static const struct { const char *text, *needle; } bad[] = {
		{ "name = x\naccel_x = -1\n", "t.machine:2: accel_x" },
		{ "max_rate_y = fast\n", "t.machine:1: max_rate_y" },
		{ "\n\nwarp = 9\n", "t.machine:3: unknown key 'warp'" },
		{ "travel = 100 100\n", "t.machine:1: travel" },
		{ "travel = 100 100 50\nplate_at = 0 0 60\n", "plate_at" },
		{ "just words\n", "t.machine:1: expected 'key = value'" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(bad); i++) {
		int r = machine_parse(&m, bad[i].text, "t.machine", err, sizeof err);
		EXPECT_MSG(r == -EINVAL && strstr(err, bad[i].needle), "case %zu: r=%d \"%s\" lacks \"%s\"", i, r, err,
			   bad[i].needle);
	}
	EXPECT(machine_load(&m, "no-such-mill", err, sizeof err) == -ENOENT);
	EXPECT(strstr(err, "no-such-mill") != NULL);

	/* PITMILL_MACHINES comes first in the search path */
	char path[512];
	snprintf(path, sizeof path, "%s/mine.machine", harness_tmpdir());
	FILE *f = fopen(path, "w");
	ASSERT(f);
	fputs("name = mine\naccel_x = 77\n", f);
	fclose(f);
	setenv("PITMILL_MACHINES", harness_tmpdir(), 1);
	EXPECT_OK(machine_load(&m, "mine", err, sizeof err));
	unsetenv("PITMILL_MACHINES");
	EXPECT_NEAR(m.accel[0], 77, 1e-12);
}

TEST(grbl_settings_dump_overrides_the_profile)
{
	machine_t m;
	machine_init_grbl_default(&m);
	char err[256] = "";
	const char *dump = "$0=10\r\n$11=0.020\r\n$110=1200.000\r\n$111=1100.000\r\n$112=400.000\r\n"
			   "$120=30.000\r\n$121=31.000\r\n$122=12.000\r\n$130=300.000\r\n$131=200.000\r\n$132=60.000\r\nok\r\n";
	ASSERT_OK(machine_apply_grbl_settings(&m, dump, "dump", err, sizeof err));
	EXPECT_NEAR(m.junction_deviation, 0.02, 1e-12);
	EXPECT_NEAR(m.max_rate[1], 1100, 1e-12);
	EXPECT_NEAR(m.accel[2], 12, 1e-12);
	EXPECT_NEAR(m.travel[2], 60, 1e-12);
	EXPECT(m.start[2] <= 60);
	int r = machine_apply_grbl_settings(&m, "$110=abc\n", "dump", err, sizeof err);
	EXPECT(r == -EINVAL && strstr(err, "dump:1: $110"));
	r = machine_apply_grbl_settings(&m, "$120=0\n", "dump", err, sizeof err);
	EXPECT(r == -EINVAL && strstr(err, "$120"));
	r = machine_apply_grbl_settings(&m, "Grbl 1.1h ['$' for help]\n", "dump", err, sizeof err);
	EXPECT(r == -EINVAL && strstr(err, "no GRBL settings"));
}

/* The same floor for a rate and an acceleration, and the same ranges,
 * whether a profile comes from a .machine file or a `$$` dump; numbers are
 * decimal, and one too small for a double is out of range, not "not a
 * number". */
TEST(machine_values_have_physical_bounds_in_files_and_dumps)
{
	static const struct { const char *text, *needle; } bad_file[] = {
		{ "accel_x = 1e-308\n", "t.machine:1: accel_x: '1e-308' out of range (each value >= 0.1" },
		{ "accel_x = 1e-320\n", "t.machine:1: accel_x: '1e-320' out of range" },
		{ "max_rate_x = 1e-3\n", "t.machine:1: max_rate_x: '1e-3' out of range (each value >= 1" },
		{ "max_rate_y = 0x10\n", "t.machine:1: max_rate_y: '0x10' is not 1 decimal number" },
		{ "max_rate_y = \x1b[2J\n", "t.machine:1: max_rate_y: '\\x1b[2J' is not 1 decimal number" },
		{ "\x1b[2J\n", "t.machine:1: expected 'key = value', got '\\x1b[2J'" },
		{ "travel = 100 0x10 50\n", "t.machine:1: travel: '100 0x10 50' is not 3 decimal numbers" },
	};
	machine_t m;
	char err[512] = "";
	for (size_t i = 0; i < ARRAY_SIZE(bad_file); i++) {
		int r = machine_parse(&m, bad_file[i].text, "t.machine", err, sizeof err);
		EXPECT_MSG(r == -EINVAL && strstr(err, bad_file[i].needle), "file case %zu: r=%d \"%s\" lacks \"%s\"", i, r,
			   err, bad_file[i].needle);
	}
	ASSERT_OK(machine_parse(&m, "max_rate_x = 1\naccel_x = 0.1\n", "t.machine", err, sizeof err));
	EXPECT_NEAR(m.accel[0], 0.1, 0);

	static const struct { const char *dump, *needle; } bad_dump[] = {
		{ "$130=1e6\n", "dump:1: $130 = 1e6 is out of range for travel (> 0 and <= 100000)" },
		{ "$110=0x10\n", "dump:1: $110: '0x10' is not a decimal number" },
		{ "$120=0.05\n", "dump:1: $120 = 0.05 is out of range for accel_x (>= 0.1" },
		{ "$111=1e-3\n", "dump:1: $111 = 1e-3 is out of range for max_rate_y (>= 1" },
		{ "$11=11\n", "dump:1: $11 = 11 is out of range for junction_deviation" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(bad_dump); i++) {
		machine_init_grbl_default(&m);
		int r = machine_apply_grbl_settings(&m, bad_dump[i].dump, "dump", err, sizeof err);
		EXPECT_MSG(r == -EINVAL && strstr(err, bad_dump[i].needle), "dump case %zu: r=%d \"%s\" lacks \"%s\"", i, r,
			   err, bad_dump[i].needle);
	}
	/* old firmware's comments after the number are still read */
	machine_init_grbl_default(&m);
	ASSERT_OK(machine_apply_grbl_settings(&m, "$110=1500.000 (x max rate, mm/min)\r\n$131=150(y max travel)\n",
					      "dump", err, sizeof err));
	EXPECT_NEAR(m.max_rate[0], 1500, 0);
	EXPECT_NEAR(m.travel[1], 150, 0);
}

/* A profile built in memory can still hold a value no file may: the time
 * must then be refused, never printed as inf or a negative time. */
TEST(estimate_refuses_a_time_that_is_not_a_time)
{
	machine_t m = test_machine();
	m.accel[0] = 1e-320;
	estimate_t e;
	char err[256] = "";
	const char *program = "G0 X10\nG0 X0\n";
	int r = estimate_gcode(&m, program, strlen(program), (const double[3]){ 0, 0, 0 }, &e, err, sizeof err);
	EXPECT_INT_EQ(r, -ERANGE);
	EXPECT_MSG(strstr(err, "not a time") && strstr(err, "max_rate and accel"), "error: %s", err);
}
