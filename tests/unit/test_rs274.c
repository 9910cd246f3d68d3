/*
 * test_rs274.c — every program pitmill writes, in every dialect, is run
 * through LinuxCNC's RS274NGC interpreter (/usr/bin/rs274 in batch mode,
 * its own HOME and working directory per run). Parsing the canonical
 * machine calls it prints, each planned pit must be reached once at its XY
 * and fed to its depth within 0.001 mm (pecks to that depth count once),
 * unplanned depths never fed, a dwell at each when one is asked for (pecked
 * or not), no feed below the material's maximum depth, no XY move below the
 * retract plane, every hop between pits longer than the long-move limit made
 * entirely at the safe height or above, and nothing outside the machine
 * envelope. Over a probed, warped surface: each pit fed to its depth below
 * the surface under it, and every XY move at least the clearance above the
 * surface it crosses (sampled densely along the move).
 */
#include "common/macro.h"
#include "planner/output/gcode.h"
#include "planner/output/heightmap.h"
#include "planner/machine.h"
#include "tests/harness.h"
#include "tests/synth.h"

#include <fcntl.h>
#include <stdarg.h>
#include <sys/stat.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define RS274 "/usr/bin/rs274"
#define RS274_TIMEOUT_S 60

/* Runs rs274 -g on dir/prog.ngc with dir as cwd and HOME; 0 if accepted. */
static int run_rs274(const char *dir)
{
	pid_t pid = fork();
	if (pid < 0)
		return -errno;
	if (pid == 0) {
		int in = open("/dev/null", O_RDONLY), out = -1;
		char log[512];
		snprintf(log, sizeof log, "%s/rs274.log", dir);
		out = open(log, O_WRONLY | O_CREAT | O_TRUNC, 0644);
		if (in < 0 || out < 0 || chdir(dir) < 0 || dup2(in, 0) < 0 || dup2(out, 1) < 0 || dup2(out, 2) < 0)
			_exit(127);
		setenv("HOME", dir, 1);
		execl(RS274, "rs274", "-g", "-v", "rs274ngc.var", "prog.ngc", "out.canon", (char *)NULL);
		_exit(127);
	}
	for (int waited_ms = 0;; waited_ms += 10) {
		int status;
		pid_t r = waitpid(pid, &status, WNOHANG);
		if (r == pid)
			return WIFEXITED(status) && WEXITSTATUS(status) == 0 ? 0 : -EINVAL;
		if (r < 0)
			return -errno;
		if (waited_ms > RS274_TIMEOUT_S * 1000) {
			kill(pid, SIGKILL);
			waitpid(pid, &status, 0);
			return -ETIMEDOUT;
		}
		nanosleep(&(struct timespec){ 0, 10 * 1000 * 1000 }, NULL);
	}
}

struct visit { long long key; double x, y, min_z; };

static long long xy_key(double x, double y)
{
	return llround(x * 1000) * 100000000ll + llround(y * 1000);
}

static int cmp_visit(const void *a, const void *b)
{
	const struct visit *p = a, *q = b;
	return p->key < q->key ? -1 : p->key > q->key;
}

struct check {
	const plan_t *plan;
	const machine_t *m;
	const gcode_options_t *o;
	const heightmap_t *surface; /* = o->surface */
	double shift[2];
	struct visit *visits;
	size_t n_visits, cap;
	size_t long_hops;     /* hops longer than the long-move limit seen */
	size_t dwells;        /* DWELL calls of the --dwell length */
	int problems;
};

static void problem(struct check *c, const char *fmt, ...) _printf_(2, 3);
static void problem(struct check *c, const char *fmt, ...)
{
	if (c->problems++ >= 5)
		return;
	char buf[512];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(buf, sizeof buf, fmt, ap);
	va_end(ap);
	harness_fail(__FILE__, __LINE__, "%s (%s, peck %g, origin %s, long move %g)", buf,
		     gcode_dialect_to_string(c->o->dialect), c->o->peck, c->o->centre_origin ? "centre" : "corner",
		     c->o->long_move);
}

/* The lowest an XY move from a to b (program coordinates) may go: the R
 * plane over a flat plate, else the clearance over the highest surface
 * sampled along it. */
static double lowest_allowed(const struct check *c, const double a[2], const double b[2])
{
	if (!c->surface)
		return c->o->retract;
	double top = -INFINITY;
	for (int k = 0; k <= 200; k++) {
		double t = k / 200.0;
		top = MAX(top, heightmap_at(c->surface, a[0] + t * (b[0] - a[0]) + c->shift[0],
					    a[1] + t * (b[1] - a[1]) + c->shift[1]));
	}
	return top + c->o->clearance;
}

static double surface_at(const struct check *c, double x, double y)
{
	return c->surface ? heightmap_at(c->surface, x + c->shift[0], y + c->shift[1]) : 0;
}

static void end_visit(struct check *c, double x, double y, double min_z)
{
	if (min_z >= INFINITY)
		return;
	if (c->n_visits == c->cap) {
		c->cap = c->cap ? 2 * c->cap : 1024;
		c->visits = realloc(c->visits, c->cap * sizeof *c->visits);
	}
	c->visits[c->n_visits++] = (struct visit){ xy_key(x, y), x, y, min_z };
}

/* Walks the canon calls: positions, feeds, visits. */
static void check_canon(struct check *c, FILE *f)
{
	char line[512];
	double pos[3] = { 0, 0, 0 }, visit_min = INFINITY;
	const double floor_z = (c->surface ? heightmap_min(c->surface) : 0) - c->plan->max_depth;
	const double safe_z = c->o->safe_height + (c->surface ? MAX(heightmap_max(c->surface), 0.0) : 0);
	/* the hop since the last pit: where it began and the lowest Z of its XY moves */
	double hop_from[2] = { NAN, NAN }, hop_min_z = INFINITY;
	while (fgets(line, sizeof line, f)) {
		const char *call = strstr(line, "STRAIGHT_TRAVERSE(");
		bool feed = false;
		if (!call && (call = strstr(line, "STRAIGHT_FEED(")))
			feed = true;
		const char *dwell = strstr(line, "DWELL(");
		if (dwell && c->o->dwell > 0 && fabs(strtod(dwell + 6, NULL) - c->o->dwell) < 1e-4)
			c->dwells++;
		if (!call) {
			if (strstr(line, "ARC_FEED") || strstr(line, "STRAIGHT_PROBE"))
				problem(c, "unexpected motion: %s", line);
			continue;
		}
		double to[3];
		if (sscanf(strchr(call, '(') + 1, "%lf, %lf, %lf", &to[0], &to[1], &to[2]) != 3) {
			problem(c, "cannot parse %s", line);
			continue;
		}
		bool xy_move = fabs(to[0] - pos[0]) > 1e-9 || fabs(to[1] - pos[1]) > 1e-9;
		if (xy_move) {
			double lowest = lowest_allowed(c, pos, to);
			if (pos[2] < lowest - 1e-6 || to[2] < lowest - 1e-6)
				problem(c, "XY move below its clearance plane %.3f: %s", lowest, line);
			if (feed)
				problem(c, "feed move across XY: %s", line);
			end_visit(c, pos[0], pos[1], visit_min);
			visit_min = INFINITY;
			hop_min_z = MIN(hop_min_z, MIN(pos[2], to[2]));
		}
		if (feed && visit_min >= INFINITY) { /* a new pit: judge the hop that led here */
			double hop = hypot(pos[0] - hop_from[0], pos[1] - hop_from[1]);
			if (c->o->long_move > 0 && hop > c->o->long_move + 0.002) {
				c->long_hops++;
				if (hop_min_z < safe_z - 1e-6)
					problem(c, "a %.3f mm hop (long move %.3f) to (%.3f, %.3f) went as low as Z%.3f, "
						"below the safe height %.3f", hop, c->o->long_move, pos[0], pos[1], hop_min_z,
						safe_z);
			}
			hop_from[0] = pos[0], hop_from[1] = pos[1];
			hop_min_z = INFINITY;
		}
		if (to[2] < floor_z - 1e-6)
			problem(c, "move below the material's maximum depth %.3f: %s", floor_z, line);
		if (feed)
			visit_min = MIN(visit_min, to[2]);
		double env[3] = { c->m->plate_at[0] + to[0] + c->shift[0], c->m->plate_at[1] + to[1] + c->shift[1],
				  c->m->plate_at[2] + to[2] };
		for (int a = 0; a < 3; a++)
			if (env[a] < -1e-6 || env[a] > c->m->travel[a] + 1e-6)
				problem(c, "outside the envelope on axis %d: %s", a, line);
		memcpy(pos, to, sizeof pos);
	}
	end_visit(c, pos[0], pos[1], visit_min);
}

static void check_pits(struct check *c)
{
	qsort(c->visits, c->n_visits, sizeof *c->visits, cmp_visit);
	size_t drilled = 0;
	for (size_t i = 0; i < c->plan->n_pits; i++) {
		const pit_t *p = &c->plan->pits[i];
		double x = p->x - c->shift[0], y = p->y - c->shift[1];
		struct visit key = { .key = xy_key(x, y) };
		struct visit *v = bsearch(&key, c->visits, c->n_visits, sizeof key, cmp_visit);
		size_t count = 0;
		if (v) {
			while (v > c->visits && v[-1].key == key.key)
				v--;
			for (; v < c->visits + c->n_visits && v->key == key.key; v++, count++)
				if (fabs(v->min_z - (surface_at(c, x, y) - p->depth)) > 0.001)
					problem(c, "pit %zu at (%.3f, %.3f) fed to %.4f, planned %.4f", i, x, y, v->min_z,
						surface_at(c, x, y) - p->depth);
		}
		size_t want = p->depth >= GCODE_MIN_DEPTH;
		drilled += want;
		if (count != want)
			problem(c, "pit %zu at (%.3f, %.3f), depth %.4f: reached %zu times, planned %zu", i, x, y, p->depth,
				count, want);
	}
	if (c->n_visits != drilled)
		problem(c, "%zu plunges for %zu planned pits", c->n_visits, drilled);
	if (c->o->dwell > 0 && c->dwells != drilled)
		problem(c, "%zu dwells of %g s for %zu planned pits", c->dwells, c->o->dwell, drilled);
}

/* Writes the program of `plan`, runs rs274 over it and checks what it
 * executed; returns the long hops seen. */
static size_t check_program(const plan_t *plan, const machine_t *m, const gcode_options_t *o, int run)
{
	char err[512] = "", dir[512], path[600];
	_cleanup_gcode_program_ gcode_program_t p = { 0 };
	if (gcode_generate(plan, m, o, &p, err, sizeof err) < 0) {
		harness_fail(__FILE__, __LINE__, "gcode_generate: %s", err);
		return 0;
	}
	snprintf(dir, sizeof dir, "%s/run%d", harness_tmpdir(), run);
	snprintf(path, sizeof path, "%s/prog.ngc", dir);
	if (mkdir(dir, 0755) < 0 || gcode_program_write(&p, path) < 0) {
		harness_fail(__FILE__, __LINE__, "cannot write %s", path);
		return 0;
	}
	int r = run_rs274(dir);
	if (r) {
		harness_fail(__FILE__, __LINE__, "rs274 refused the %s program (%s, see %s/rs274.log)",
			     gcode_dialect_to_string(o->dialect), strerror(-r), dir);
		return 0;
	}
	snprintf(path, sizeof path, "%s/out.canon", dir);
	FILE *f = fopen(path, "r");
	if (!f) {
		harness_fail(__FILE__, __LINE__, "rs274 wrote no %s", path);
		return 0;
	}
	struct check c = { .plan = plan, .m = m, .o = o, .surface = o->surface,
			   .shift = { o->centre_origin ? plan->width / 2 : 0, o->centre_origin ? plan->height / 2 : 0 } };
	check_canon(&c, f);
	fclose(f);
	check_pits(&c);
	free(c.visits);
	return c.long_hops;
}

TEST(rs274_accepts_every_dialect_and_drills_exactly_the_plan)
{
	if (access(RS274, X_OK) != 0)
		SKIP(RS274 " (Debian linuxcnc-uspace) is not installed");
	machine_t m;
	char err[512] = "";
	ASSERT_OK(machine_load(&m, "desktop-mill", err, sizeof err));
	uint64_t rng = 2026;
	int runs = 0;
	size_t long_hops = 0;
	for (uint64_t seed = 1; seed <= 4; seed++) {
		_cleanup_plan_ plan_t plan;
		double w = 20 + 30 * synth_uniform(&rng), h = 20 + 30 * synth_uniform(&rng);
		ASSERT(synth_blue_noise(&plan, w, h, seed) == 0);
		plan.pits[0].depth = 0;                 /* white: not drilled */
		plan.pits[1].depth = plan.max_depth;    /* the deepest the material allows */
		plan.pits[2].depth = 0.0004;            /* rounds to nothing: not drilled */
		for (int dialect = GCODE_GRBL; dialect <= GCODE_MACH3; dialect++) {
			gcode_options_t o;
			gcode_options_init(&o);
			o.dialect = (gcode_dialect_t)dialect;
			o.peck = synth_random(&rng) % 2 ? 0.35 : 0;
			o.dwell = synth_random(&rng) % 3 == 0 ? 0.2 : 0;
			o.retract = synth_random(&rng) % 2 ? 0.5 : 1.25;
			o.centre_origin = synth_random(&rng) % 2;
			o.line_numbers = synth_random(&rng) % 2;
			o.spindle = synth_random(&rng) % 4 != 0;
			o.retract_to_safe = synth_random(&rng) % 4 == 0;
			o.work_offset = 54 + (int)(synth_random(&rng) % 2);
			static const double long_moves[] = { 0, 2.5, 6 }; /* each dialect gets each */
			o.long_move = long_moves[(seed + (uint64_t)dialect) % ARRAY_SIZE(long_moves)];
			if (dialect != GCODE_GRBL && seed == (uint64_t)dialect) { /* G83 takes no P: spelt out */
				o.peck = 0.35;
				o.dwell = 0.2;
			}
			long_hops += check_program(&plan, &m, &o, runs++);
		}
	}
	/* the long-move rule was exercised, not just vacuously true */
	EXPECT_MSG(long_hops >= 10, "only %zu long hops in all the runs", long_hops);
}

/* A board bowed 0.3 mm and twisted, probed on a coarse grid: in every
 * dialect each pit is measured from the surface under it and no XY move
 * comes closer to the surface than the clearance, pecks and long hops
 * included. */
TEST(rs274_drills_from_the_probed_surface_and_hops_over_it)
{
	if (access(RS274, X_OK) != 0)
		SKIP(RS274 " (Debian linuxcnc-uspace) is not installed");
	machine_t m;
	char err[512] = "";
	ASSERT_OK(machine_load(&m, "desktop-mill", err, sizeof err));
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 40, 30, 7) == 0);
	_cleanup_heightmap_ heightmap_t map = { 0 };
	ASSERT_OK(heightmap_init_grid(&map, 0, 0, plan.width, plan.height, 5, 4));
	synth_warped_board(&map, 0.3, 0.1, -0.1);
	int run = 100;
	for (int dialect = GCODE_GRBL; dialect <= GCODE_MACH3; dialect++)
		for (int variant = 0; variant < 3; variant++) {
			gcode_options_t o;
			gcode_options_init(&o);
			o.dialect = (gcode_dialect_t)dialect;
			o.surface = &map;
			o.clearance = 0.15;
			o.peck = variant == 1 ? 0.35 : 0;
			o.long_move = variant == 2 ? 3 : 0;
			o.centre_origin = variant == 2;
			check_program(&plan, &m, &o, run++);
		}
	/* and a pit off the map is refused, naming it */
	gcode_options_t o;
	gcode_options_init(&o);
	_cleanup_heightmap_ heightmap_t small = { 0 };
	ASSERT_OK(heightmap_init_grid(&small, 0, 0, plan.width / 2, plan.height, 2, 2));
	o.surface = &small;
	_cleanup_gcode_program_ gcode_program_t p = { 0 };
	EXPECT(gcode_generate(&plan, &m, &o, &p, err, sizeof err) == -EDOM);
	EXPECT_MSG(strstr(err, "lies outside the height map") != NULL, "%s", err);
}

TEST(rs274_agrees_that_a_broken_program_is_broken)
{
	/* the peer is really checking, and the estimator refuses what it
	 * refuses: a G83 without Q, a cycle started without R (R carries over
	 * only to further holes of the same cycle) */
	if (access(RS274, X_OK) != 0)
		SKIP(RS274 " (Debian linuxcnc-uspace) is not installed");
	static const struct { const char *program; bool valid; } cases[] = {
		{ "G21 G90\nG0 Z5\nG99 G83 X1 Y1 Z-1 R0.5 F100\nM30\n", false },
		{ "G21 G90\nG0 Z5\nG81 X1 Y1 Z-1 F100\nM30\n", false },
		{ "G21 G90\nG0 Z5\nG99 G81 X1 Y1 Z-1 R0.5 F100\nG82 X2 Y2 P0.5\nM30\n", false },
		{ "G21 G90\nG0 Z5\nG99 G81 X1 Y1 Z-1 R0.5 F100\nG0 Z5\nG81 X2 Y2 Z-1\nM30\n", false },
		{ "G21 G90\nG0 Z5\nG99 G81 X1 Y1 Z-1 R0.5 F100\nX2 Y2\nM30\n", true },
	};
	machine_t m;
	machine_init_grbl_default(&m);
	for (size_t i = 0; i < ARRAY_SIZE(cases); i++) {
		char dir[512], path[600], err[256] = "";
		snprintf(dir, sizeof dir, "%s/case%zu", harness_tmpdir(), i);
		ASSERT(mkdir(dir, 0755) == 0);
		snprintf(path, sizeof path, "%s/prog.ngc", dir);
		FILE *f = fopen(path, "w");
		ASSERT(f);
		fputs(cases[i].program, f);
		fclose(f);
		int rs = run_rs274(dir);
		estimate_t e;
		int est = estimate_gcode(&m, cases[i].program, strlen(cases[i].program), (const double[3]){ 0, 0, 5 }, &e,
					 err, sizeof err);
		EXPECT_MSG((rs == 0) == cases[i].valid, "case %zu: rs274 returned %d", i, rs);
		EXPECT_MSG((est == 0) == cases[i].valid, "case %zu: the estimator returned %d (%s)", i, est, err);
	}
}
