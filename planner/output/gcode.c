/*
 * gcode.c — writes a plan as an RS274 program (see gcode.h for the dialects
 * and the in-memory form the daemon streams from).
 *
 * A pit is drilled the same way in every dialect, only spelt differently:
 * rapid across at the R plane (just above the surface, so the tool clears
 * the plate but wastes no time climbing), feed down at the plunge feed to the
 * pit's depth (in pecks of `peck` when deeper, clearing chips at R), dwell if
 * asked, rapid back to R. The safe height is used where a move may cross
 * something — coming from the start position, leaving at the end, and a hop
 * longer than `long_move`, which may pass over a clamp or a warped stretch of
 * plate far from the pits it joins — and for every hop when retract_to_safe
 * asks for a naive program to compare with. A long hop climbs to the safe
 * height with its own `G0 Z` before it moves: in the canned-cycle dialects
 * that ends the cycle's modal group, so the next cycle is written in full,
 * and its preliminary move (XY at the current height, then down to R) makes
 * the hop up there and comes down to R only over the pit.
 *
 * The program is generated twice: once to estimate its time on the
 * machine, once more with that estimate in the header. The header has a fixed
 * number of lines, so the line map is the same both times.
 */
#include "planner/output/gcode.h"
#include "planner/errmsg.h"
#include "planner/order/order.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "common/parse.h"

#include <math.h>
#include <stdarg.h>
#include <string.h>

#define GRBL_MAX_LINE 80

static const char *const dialect_names[] = { [GCODE_GRBL] = "grbl", [GCODE_LINUXCNC] = "linuxcnc",
					     [GCODE_MACH3] = "mach3" };

int gcode_dialect_from_string(const char *s, gcode_dialect_t *ret)
{
	for (size_t i = 0; i < ARRAY_SIZE(dialect_names); i++)
		if (!strcmp(s, dialect_names[i])) {
			*ret = (gcode_dialect_t)i;
			return 0;
		}
	return -EINVAL;
}

const char *gcode_dialect_to_string(gcode_dialect_t d)
{
	return (size_t)d < ARRAY_SIZE(dialect_names) ? dialect_names[d] : "?";
}

void gcode_options_init(gcode_options_t *o)
{
	*o = (gcode_options_t){
		.dialect = GCODE_GRBL,
		.retract = 0.5,
		.safe_height = 5.0,
		.peck = 0,
		.spindle = true,
		.work_offset = 54,
		.clearance = 0.15,
	};
}

/* The numeric options and what each may be. The lower bounds keep a program
 * drillable: an R plane on or below the surface would drag the tool across
 * the plate, a feed of zero would never reach the bottom. */
static const struct numeric_option {
	const char *name;
	size_t offset;
	double lo, hi;
	const char *what;
} numeric_options[] = {
	{ "retract", offsetof(gcode_options_t, retract), 0.01, 100, "a height in mm" },
	{ "safe_height", offsetof(gcode_options_t, safe_height), 0.01, 500, "a height in mm" },
	{ "long_move", offsetof(gcode_options_t, long_move), 0, 1e5, "a hop length in mm (0: never)" },
	{ "peck", offsetof(gcode_options_t, peck), 0, 100, "a peck depth in mm" },
	{ "dwell", offsetof(gcode_options_t, dwell), 0, 60, "a dwell in seconds" },
	{ "plunge_feed", offsetof(gcode_options_t, plunge_feed), 0.1, 1e5, "a feed in mm/min" },
	{ "spindle_rpm", offsetof(gcode_options_t, spindle_rpm), 1, 1e6, "a spindle speed in rpm" },
	{ "clearance", offsetof(gcode_options_t, clearance), 0.01, 100, "a height in mm" },
};

static bool same_option_name(const char *a, const char *b)
{
	for (; *a && *b; a++, b++)
		if (*a != *b && !((*a == '-' || *a == '_') && (*b == '-' || *b == '_')))
			return false;
	return *a == *b;
}

int gcode_option_set(gcode_options_t *o, const char *name, const char *value, char *msg, size_t msgsz)
{
	for (size_t i = 0; i < ARRAY_SIZE(numeric_options); i++) {
		const struct numeric_option *n = &numeric_options[i];
		if (!same_option_name(name, n->name))
			continue;
		if (parse_real(value, n->lo, n->hi, (double *)((char *)o + n->offset)) == 0)
			return 0;
		return errmsg(msg, msgsz, -EINVAL, "'%s' is not %s from %.10g to %.10g", value, n->what, n->lo, n->hi);
	}
	return -ENOENT;
}

/* Fixed precision, and never "-0.000": the same number always prints the same. */
struct num { char s[24]; };
static struct num mm(double v)
{
	struct num n;
	snprintf(n.s, sizeof n.s, "%.3f", v);
	if (!strcmp(n.s, "-0.000"))
		strcpy(n.s, "0.000");
	return n;
}

/* The value a reader of the program gets back, so pecks computed here land
 * where LinuxCNC computes them from the printed R, Q and Z. */
static double as_written(double v)
{
	return strtod(mm(v).s, NULL);
}

/* A feed word: three decimals, so that the slowest feed a material may give
 * (MATERIAL_FEED_MIN, 0.001 mm/min) still prints as itself, with trailing
 * zeros after the first decimal dropped ("F150.0", "F0.04"). */
static struct num feed(double v)
{
	struct num n = mm(v);
	size_t len = strlen(n.s);
	while (len > 0 && n.s[len - 1] == '0' && n.s[len - 2] != '.')
		n.s[--len] = 0;
	return n;
}

struct writer {
	char *buf;
	size_t len, cap;
	size_t *start;
	size_t n, cap_lines;
	bool numbers;
	int r;
};

static void emit(struct writer *w, const char *fmt, ...) _printf_(2, 3);
static void emit(struct writer *w, const char *fmt, ...)
{
	if (w->r < 0)
		return;
	char line[256];
	int k = w->numbers ? snprintf(line, sizeof line, "N%zu ", (w->n + 1) * 10) : 0;
	va_list ap;
	va_start(ap, fmt);
	int m = vsnprintf(line + k, sizeof line - (size_t)k, fmt, ap);
	va_end(ap);
	if (m < 0 || (size_t)(k + m) >= sizeof line - 1) {
		w->r = -E2BIG;
		return;
	}
	size_t len = (size_t)(k + m);
	if (w->len + len + 2 > w->cap) {
		size_t cap = MAX(2 * w->cap, w->len + len + 4096);
		char *p = realloc(w->buf, cap);
		if (!p) {
			w->r = -ENOMEM;
			return;
		}
		w->buf = p;
		w->cap = cap;
	}
	if (w->n + 2 > w->cap_lines) {
		size_t cap = MAX(2 * w->cap_lines, 1024);
		size_t *p = realloc(w->start, cap * sizeof *p);
		if (!p) {
			w->r = -ENOMEM;
			return;
		}
		w->start = p;
		w->cap_lines = cap;
	}
	w->start[w->n++] = w->len;
	memcpy(w->buf + w->len, line, len);
	w->len += len;
	w->buf[w->len++] = '\n';
	w->buf[w->len] = 0;
	w->start[w->n] = w->len;
}

/* Header text goes into parenthesised comments: keep it to characters every
 * controller takes in a comment (no parentheses, nothing GRBL acts on). */
static void comment_safe(char *dst, size_t dstsz, const char *src)
{
	size_t k = 0;
	for (; *src && k + 1 < dstsz; src++) {
		unsigned char c = (unsigned char)*src;
		bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
			  strchr(" .,:_+-/=*#", c);
		dst[k++] = ok && c ? (char)c : '_';
	}
	dst[k] = 0;
}

struct ctx {
	const plan_t *plan;
	const machine_t *m;
	const gcode_options_t *o;
	double shift[2];      /* plate corner -> program origin */
	double safe_z;        /* the safe height over the highest surface */
	double feed, rpm;
	char *err;
	size_t errsz;
};

static void program_xy(const struct ctx *c, const pit_t *p, double *x, double *y)
{
	*x = p->x - c->shift[0];
	*y = p->y - c->shift[1];
}

/* The surface under a pit: probed, or the nominal z = 0. */
static double surface_under(const struct ctx *c, const pit_t *p)
{
	return c->o->surface ? heightmap_at(c->o->surface, p->x, p->y) : 0;
}

/* The R plane of a pit: where its feed starts and its pecks return to. */
static double pit_r_plane(const struct ctx *c, const pit_t *p)
{
	return c->o->surface ? surface_under(c, p) + c->o->clearance : c->o->retract;
}

/* A program point is inside the envelope when, placed through plate_at, it
 * lies in [0, travel] on every axis. */
static int check_envelope(const struct ctx *c, double x, double y, double z, const char *what)
{
	static const char axis[] = "XYZ";
	double env[3] = { c->m->plate_at[0] + x + c->shift[0], c->m->plate_at[1] + y + c->shift[1],
			  c->m->plate_at[2] + z };
	for (int a = 0; a < 3; a++)
		if (env[a] < -1e-9 || env[a] > c->m->travel[a] + 1e-9)
			return errmsg(c->err, c->errsz, -EDOM,
				    "%s at program %c%.3f would leave machine '%s': %c travel is 0..%g mm and the plate's "
				    "corner sits at %g (plate_at); choose another machine profile, --origin or height",
				    what, axis[a], a == 0 ? x : a == 1 ? y : z, c->m->name, axis[a], c->m->travel[a],
				    c->m->plate_at[a]);
	return 0;
}

static void emit_header(struct writer *w, const struct ctx *c, const char *estimate)
{
	char job[64], material[64], machine[64];
	comment_safe(job, sizeof job, c->o->job[0] ? c->o->job : "unnamed");
	comment_safe(material, sizeof material, c->plan->material[0] ? c->plan->material : "unknown");
	comment_safe(machine, sizeof machine, c->m->name);
	emit(w, "(pitmill job %.40s)", job);
	emit(w, "(material %.30s, %zu pits, est. %s)", material, c->plan->n_pits, estimate);
	emit(w, "(plate %sx%s mm, origin %s, %s, machine %.20s)", mm(c->plan->width).s, mm(c->plan->height).s,
	     c->o->centre_origin ? "centre" : "corner", gcode_dialect_to_string(c->o->dialect), machine);
}

static void emit_preamble(struct writer *w, const struct ctx *c)
{
	const gcode_options_t *o = c->o;
	if (o->dialect == GCODE_GRBL)
		emit(w, "G21 G90 G17 G94");
	else
		emit(w, "G21 G90 G17 G94 G40 G49 G80");
	if (o->dialect == GCODE_LINUXCNC)
		emit(w, "G64 P0.01");
	emit(w, "G%d", o->work_offset);
	emit(w, "G0 Z%s", mm(c->safe_z).s);
	if (o->spindle) {
		emit(w, "M3 S%.0f", c->rpm);
		if (c->m->spindle_spinup > 0)
			emit(w, "G4 P%s", mm(c->m->spindle_spinup).s);
	}
}

static bool pecked(const gcode_options_t *o, double depth)
{
	return o->peck > 0 && depth > o->peck;
}

/* LinuxCNC's and Mach3's G83 takes no P, so a pit that is both pecked and
 * dwelt in is spelt out with G0/G1/G4 in those dialects too. */
static bool spelt_out(const gcode_options_t *o, double depth)
{
	return o->dialect == GCODE_GRBL || o->surface || (pecked(o, depth) && o->dwell > 0);
}

/* One pit spelt out: where it is, the heights it is drilled between. */
struct pit_moves {
	double x, y, depth;
	double r;           /* R plane: the feed starts here, pecks return here */
	double bottom;      /* the pit's floor, program z */
	bool rapid_to_r;    /* the tool is above R and rapids down to it first */
	double retract_to;  /* where the retract after it goes */
};

/* The cycle spelt out (GRBL, which has no canned cycles, and see
 * spelt_out()). Pecks follow LinuxCNC's G83 so that every dialect drills
 * (and is estimated) alike. */
static void emit_pit_moves(struct writer *w, const struct ctx *c, const struct pit_moves *pm, bool feed_set)
{
	const gcode_options_t *o = c->o;
	const char *r = mm(pm->r).s;
	char f[32] = "";
	if (!feed_set)
		snprintf(f, sizeof f, " F%s", feed(c->feed).s);
	emit(w, "G0 X%s Y%s", mm(pm->x).s, mm(pm->y).s);
	if (pm->rapid_to_r)
		emit(w, "G0 Z%s", r);
	if (pecked(o, pm->depth)) {
		double top = as_written(pm->r), bottom = as_written(pm->bottom), peck = as_written(o->peck);
		size_t n = estimate_peck_levels(top, bottom, peck, NULL, 0);
		double *level = malloc(n * sizeof *level);
		if (!level) {
			w->r = -ENOMEM;
			return;
		}
		estimate_peck_levels(top, bottom, peck, level, n);
		for (size_t i = 0; i + 1 < n; i++) {
			emit(w, "G1 Z%s%s", mm(level[i]).s, f);
			f[0] = 0;
			emit(w, "G0 Z%s", r);
			emit(w, "G0 Z%s", mm(level[i] + PECK_RAPID_BACK_MM).s);
		}
		free(level);
	}
	emit(w, "G1 Z%s%s", mm(pm->bottom).s, f);
	if (o->dwell > 0)
		emit(w, "G4 P%s", mm(o->dwell).s);
	emit(w, "G0 Z%s", mm(pm->retract_to).s);
}

/* With a probed surface, the approach from hop height to a pit's R plane:
 * a short rapid spends most of its time accelerating, so below some
 * distance feeding the gap is sooner. Pecks always start from R. */
static bool rapid_approach_is_sooner(const struct ctx *c, double gap, double depth)
{
	if (!(gap > 1e-6))
		return false;
	if (pecked(c->o, depth))
		return true;
	double delta[3] = { 0, 0, gap };
	return estimate_rapid_time(c->m, delta) < gap / (c->feed / 60.0);
}

/* Is the hop from the last pit drilled (none yet: `from` NULL) to (x, y) one
 * to make at the safe height? */
static bool long_hop(const gcode_options_t *o, const double *from, double x, double y)
{
	return o->long_move > 0 && from && hypot(x - from[0], y - from[1]) > o->long_move;
}

/* With a probed surface, the height of the hop from pit a to pit b (b NULL:
 * the end of the program): the clearance over the highest surface the hop
 * crosses, or the safe height for a long hop and the last one. */
static double hop_height(const struct ctx *c, const pit_t *a, const pit_t *b)
{
	if (!b || long_hop(c->o, (const double[2]){ a->x, a->y }, b->x, b->y))
		return c->safe_z;
	return heightmap_max_over(c->o->surface, a->x, a->y, b->x, b->y) + c->o->clearance;
}

/* LinuxCNC / Mach3: one cycle line per pit; the cycle words are repeated
 * only when the kind of cycle changes. */
static void emit_pit_cycle(struct writer *w, const struct ctx *c, double x, double y, double depth,
			   int *cycle)
{
	const gcode_options_t *o = c->o;
	int kind = pecked(o, depth) ? 83 : o->dwell > 0 ? 82 : 81;
	if (kind == *cycle) {
		emit(w, "X%s Y%s Z%s", mm(x).s, mm(y).s, mm(-depth).s);
		return;
	}
	char extra[32] = "";
	if (kind == 83)
		snprintf(extra, sizeof extra, " Q%s", mm(o->peck).s);
	else if (kind == 82)
		snprintf(extra, sizeof extra, " P%s", mm(o->dwell).s);
	emit(w, "G%d G%d X%s Y%s Z%s R%s%s F%s", o->retract_to_safe ? 98 : 99, kind, mm(x).s, mm(y).s,
	     mm(-depth).s, mm(o->retract).s, extra, feed(c->feed).s);
	*cycle = kind;
}

static int generate(const struct ctx *c, const char *estimate, gcode_program_t *p)
{
	const gcode_options_t *o = c->o;
	const plan_t *plan = c->plan;
	struct writer w = { .numbers = o->line_numbers };
	_cleanup_free_ size_t *pit_line = malloc((plan->n_pits ? plan->n_pits : 1) * sizeof *pit_line);
	if (!pit_line)
		return -ENOMEM;

	emit_header(&w, c, estimate);
	emit_preamble(&w, c);
	bool feed_set = false, high = true; /* the preamble leaves the tool at the safe height */
	int cycle = 0;
	double last[2], *from = NULL;       /* the last pit drilled */
	double tool_z = c->safe_z;          /* with a surface: where the last retract left the tool */
	size_t next = o->first_pit;         /* the next pit that is drilled at all */
	for (size_t i = 0; i < plan->n_pits; i++) {
		if (i < o->first_pit) {
			pit_line[i] = GCODE_NO_LINE;
			continue;
		}
		const pit_t *pit = &plan->pits[i];
		double x, y;
		program_xy(c, pit, &x, &y);
		if (pit->depth >= GCODE_MIN_DEPTH) {
			if (!high && long_hop(o, from, x, y)) {
				emit(&w, "G0 Z%s", mm(c->safe_z).s);
				high = true;
				cycle = 0;
			}
			if (spelt_out(o, pit->depth)) {
				struct pit_moves pm = { .x = x, .y = y, .depth = pit->depth, .r = pit_r_plane(c, pit),
							.bottom = surface_under(c, pit) - pit->depth, .rapid_to_r = high,
							.retract_to = o->retract_to_safe ? c->safe_z : o->retract };
				if (o->surface) {
					for (next = MAX(next, i + 1); next < plan->n_pits; next++)
						if (plan->pits[next].depth >= GCODE_MIN_DEPTH)
							break;
					pm.rapid_to_r = rapid_approach_is_sooner(c, tool_z - pm.r, pit->depth);
					pm.retract_to = hop_height(c, pit, next < plan->n_pits ? &plan->pits[next] : NULL);
					tool_z = pm.retract_to;
				}
				emit_pit_moves(&w, c, &pm, feed_set);
				cycle = 0; /* G0/G1 ended the cycle's modal group */
			} else
				emit_pit_cycle(&w, c, x, y, pit->depth, &cycle);
			feed_set = true; /* the first G1 or cycle line gave F */
			high = o->retract_to_safe || (o->surface && tool_z >= c->safe_z);
			last[0] = x, last[1] = y;
			from = last;
		}
		pit_line[i] = w.n - 1;
	}
	if (o->dialect != GCODE_GRBL)
		emit(&w, "G80 G98");
	emit(&w, "G0 Z%s", mm(c->safe_z).s);
	if (o->spindle)
		emit(&w, "M5");
	emit(&w, "M30");
	if (w.r < 0) {
		free(w.buf);
		free(w.start);
		return w.r;
	}
	*p = (gcode_program_t){ .text = w.buf, .len = w.len, .n_lines = w.n, .line_start = w.start,
				.n_pits = plan->n_pits, .pit_line = TAKE_PTR(pit_line), .first_pit = o->first_pit };
	return 0;
}

/* GRBL executes real-time bytes wherever they appear and takes 80
 * characters a line: a program that breaks either is a bug here, not input. */
static int check_grbl_lines(const gcode_program_t *p, char *err, size_t errsz)
{
	for (size_t i = 0; i < p->n_lines; i++) {
		size_t len;
		const char *s = gcode_program_line(p, i, &len);
		if (len > GRBL_MAX_LINE)
			return errmsg(err, errsz, -E2BIG, "line %zu is %zu characters, GRBL takes %d", i + 1, len,
				    GRBL_MAX_LINE);
		for (size_t k = 0; k < len; k++)
			if (strchr("?!~", s[k]) || (unsigned char)s[k] >= 0x80)
				return errmsg(err, errsz, -EILSEQ, "line %zu holds a GRBL real-time byte", i + 1);
	}
	return 0;
}

/* LinuxCNC refuses a G83 of more pecks than the estimator follows, and a
 * GRBL program would spell every one out: refuse a peck too small for the
 * deepest pit before either happens, naming the option. */
static int check_peck_count(const struct ctx *c)
{
	const gcode_options_t *o = c->o;
	if (!(o->peck > 0))
		return 0;
	for (size_t i = o->first_pit; i < c->plan->n_pits; i++) {
		const pit_t *p = &c->plan->pits[i];
		double pecks = (as_written(pit_r_plane(c, p)) - as_written(surface_under(c, p) - p->depth)) /
			       as_written(o->peck);
		if (p->depth >= GCODE_MIN_DEPTH && pecked(o, p->depth) && pecks > ESTIMATE_MAX_PECKS)
			return errmsg(c->err, c->errsz, -EINVAL, "--peck %g mm: pit %zu, %g mm deep below an R plane %g mm "
				    "up, would take %.0f pecks, more than the %d a pit may take; give a larger peck depth",
				    o->peck, i, p->depth, o->retract, ceil(pecks), ESTIMATE_MAX_PECKS);
	}
	return 0;
}

static int check_options(const struct ctx *c)
{
	const gcode_options_t *o = c->o;
	if (!(o->retract > 0))
		return errmsg(c->err, c->errsz, -EINVAL, "retract plane %g mm: must be above the surface (> 0)", o->retract);
	if (o->surface && !(o->clearance > 0))
		return errmsg(c->err, c->errsz, -EINVAL, "clearance %g mm over the probed surface: must be > 0", o->clearance);
	for (size_t i = o->first_pit; o->surface && i < c->plan->n_pits; i++) {
		const pit_t *p = &c->plan->pits[i];
		if (p->depth >= GCODE_MIN_DEPTH && !heightmap_covers(o->surface, p->x, p->y))
			return errmsg(c->err, c->errsz, -EDOM, "pit %zu at %.3f, %.3f mm lies outside the height map "
				    "(probed %.3f..%.3f x %.3f..%.3f mm): probe the whole drilled area", i, p->x, p->y,
				    o->surface->origin[0], o->surface->origin[0] + o->surface->step[0] * (double)(o->surface->nx - 1),
				    o->surface->origin[1], o->surface->origin[1] + o->surface->step[1] * (double)(o->surface->ny - 1));
	}
	if (!(o->safe_height >= o->retract))
		return errmsg(c->err, c->errsz, -EINVAL, "safe height %g mm is below the retract plane %g mm",
			    o->safe_height, o->retract);
	if (!(o->long_move >= 0))
		return errmsg(c->err, c->errsz, -EINVAL, "long move %g mm: must be a hop length >= 0 (0: never rise "
			    "between pits)", o->long_move);
	if (!(o->peck >= 0) || !(o->dwell >= 0))
		return errmsg(c->err, c->errsz, -EINVAL, "peck depth and dwell must be >= 0");
	if (o->peck > 0 && o->peck < 0.01)
		return errmsg(c->err, c->errsz, -EINVAL, "peck depth %g mm is below 0.01 mm", o->peck);
	if (o->work_offset < 54 || o->work_offset > 59)
		return errmsg(c->err, c->errsz, -EINVAL, "work offset G%d: allowed G54..G59", o->work_offset);
	if (o->first_pit > c->plan->n_pits)
		return errmsg(c->err, c->errsz, -EINVAL, "first pit %zu: the plan has %zu pits", o->first_pit,
			    c->plan->n_pits);
	if (!(c->feed > 0))
		return errmsg(c->err, c->errsz, -EINVAL, "no plunge feed: the plan's material gives none, so pass one "
			    "(--plunge-feed MM_PER_MIN)");
	const char *feed_from = o->plunge_feed > 0 ? "the plunge_feed option (--plunge-feed)" :
				"the plan's material plunge_feed";
	if (!(strtod(feed(c->feed).s, NULL) > 0))
		return errmsg(c->err, c->errsz, -EINVAL, "plunge feed %g mm/min (%s) prints as F%s, which never reaches "
			    "the bottom; give at least 0.001 mm/min", c->feed, feed_from, feed(c->feed).s);
	if (o->spindle) {
		const char *rpm_from = o->spindle_rpm > 0 ? "the spindle_rpm option (--spindle-rpm)" :
				       "the plan's material spindle_rpm";
		if (!(c->rpm > 0))
			return errmsg(c->err, c->errsz, -EINVAL, "no spindle speed: the plan's material gives none, so "
				    "pass one (--spindle-rpm RPM) or --no-spindle");
		if (c->m->spindle_max > 0 && (c->rpm < c->m->spindle_min || c->rpm > c->m->spindle_max))
			return errmsg(c->err, c->errsz, -EINVAL, "spindle speed %g rpm (%s) is outside machine '%s' range "
				    "%g..%g rpm", c->rpm, rpm_from, c->m->name, c->m->spindle_min, c->m->spindle_max);
		/* M3 S is written in whole rpm: S0 would plunge a stopped tool */
		if (round(c->rpm) < MAX(c->m->spindle_min, 1.0))
			return errmsg(c->err, c->errsz, -EINVAL, "spindle speed %g rpm (%s) would be commanded as M3 S%.0f, "
				    "below %g rpm (machine '%s' spindle_min, and never less than 1); give a real speed",
				    c->rpm, rpm_from, round(c->rpm), MAX(c->m->spindle_min, 1.0), c->m->name);
	}
	return check_peck_count(c);
}

/* The highest the tool goes: the safe height, or — when a peck is shallower
 * than LinuxCNC's rapid back-off — the first back-off, which comes down to
 * PECK_RAPID_BACK_MM above a level only `peck` below R, so above R and
 * perhaps above the safe height too. */
static double highest_z(const struct ctx *c)
{
	const gcode_options_t *o = c->o;
	double top = c->safe_z;
	for (size_t i = o->first_pit; i < c->plan->n_pits; i++) {
		const pit_t *p = &c->plan->pits[i];
		if (p->depth >= GCODE_MIN_DEPTH && pecked(o, p->depth))
			top = MAX(top, as_written(pit_r_plane(c, p)) - as_written(o->peck) + PECK_RAPID_BACK_MM);
	}
	return top;
}

static int check_program_envelope(const struct ctx *c)
{
	const gcode_options_t *o = c->o;
	const double top = highest_z(c);
	int r = check_envelope(c, 0, 0, top, top > c->safe_z ? "a peck's rapid back-off" : "the safe height");
	for (size_t i = o->first_pit; i < c->plan->n_pits && r >= 0; i++) {
		const pit_t *p = &c->plan->pits[i];
		if (p->depth < GCODE_MIN_DEPTH)
			continue;
		double x, y;
		char what[48];
		program_xy(c, p, &x, &y);
		snprintf(what, sizeof what, "pit %zu", i);
		r = check_envelope(c, x, y, top, what);
		if (r >= 0)
			r = check_envelope(c, x, y, surface_under(c, p) - p->depth, what);
	}
	return r;
}

void gcode_start_position(const plan_t *plan, const machine_t *m, bool centre_origin, double ret[3])
{
	machine_start_on_plate(m, ret);
	if (centre_origin) {
		ret[0] -= plan->width / 2;
		ret[1] -= plan->height / 2;
	}
}

static void format_duration(char *buf, size_t sz, double s)
{
	long t = lround(s);
	snprintf(buf, sz, "%ldh%02ldm%02lds", t / 3600, t / 60 % 60, t % 60);
}

int gcode_generate(const plan_t *plan, const machine_t *m, const gcode_options_t *o, gcode_program_t *ret,
		   char *err, size_t errsz)
{
	char why[512];
	if (plan_check_manufacturable(plan, why, sizeof why) < 0)
		return errmsg(err, errsz, -EDOM, "the plan is not manufacturable, refusing to write a program: %s", why);
	struct ctx c = {
		.plan = plan, .m = m, .o = o, .err = err, .errsz = errsz,
		.shift = { o->centre_origin ? plan->width / 2 : 0, o->centre_origin ? plan->height / 2 : 0 },
		.feed = o->plunge_feed > 0 ? o->plunge_feed : plan->plunge_feed,
		.rpm = o->spindle_rpm > 0 ? o->spindle_rpm : plan->spindle_rpm,
		.safe_z = o->safe_height + (o->surface ? MAX(heightmap_max(o->surface), 0.0) : 0),
	};
	/* The material's speed is a recommendation: a machine that cannot reach
	 * it runs at its nearest. A speed asked for explicitly is checked below. */
	if (!(o->spindle_rpm > 0) && c.rpm > 0 && m->spindle_max > 0)
		c.rpm = CLAMP(c.rpm, m->spindle_min, m->spindle_max);
	int r = check_options(&c);
	if (r >= 0)
		r = check_program_envelope(&c);
	if (r < 0)
		return r;

	double start[3];
	gcode_start_position(plan, m, o->centre_origin, start);
	gcode_program_t draft = { 0 };
	r = generate(&c, "pending", &draft);
	if (r < 0)
		return errmsg(err, errsz, r, "cannot build the program: %s", strerror(-r));
	estimate_t e;
	r = estimate_gcode(m, draft.text, draft.len, start, &e, err, errsz);
	gcode_program_free(&draft);
	if (r < 0)
		return r;
	/* With the spindle left to the daemon, it still waits for the VFD to
	 * reach speed before the first pit. */
	if (!o->spindle) {
		e.dwell_s += m->spindle_spinup;
		e.total_s += m->spindle_spinup;
	}
	char est[32];
	format_duration(est, sizeof est, e.total_s);
	r = generate(&c, est, ret);
	if (r < 0)
		return errmsg(err, errsz, r, "cannot build the program: %s", strerror(-r));
	ret->estimate = e;
	ret->spindle_rpm = c.rpm;
	memcpy(ret->start, start, sizeof start);
	if (o->dialect == GCODE_GRBL && (r = check_grbl_lines(ret, err, errsz)) < 0) {
		gcode_program_free(ret);
		return r;
	}
	return 0;
}

void gcode_program_free(gcode_program_t *p)
{
	free(p->text);
	free(p->line_start);
	free(p->pit_line);
	*p = (gcode_program_t){ 0 };
}

const char *gcode_program_line(const gcode_program_t *p, size_t i, size_t *ret_len)
{
	if (i >= p->n_lines) {
		*ret_len = 0;
		return "";
	}
	*ret_len = p->line_start[i + 1] - p->line_start[i] - 1;
	return p->text + p->line_start[i];
}

int gcode_program_write(const gcode_program_t *p, const char *path)
{
	return write_output_file(path, p->text, p->len, 0644);
}

static int estimate_with(const plan_t *plan, const machine_t *m, gcode_options_t o, bool to_safe, estimate_t *ret,
			 char *err, size_t errsz)
{
	_cleanup_gcode_program_ gcode_program_t p = { 0 };
	o.retract_to_safe = to_safe;
	o.dialect = GCODE_GRBL;
	int r = gcode_generate(plan, m, &o, &p, err, errsz);
	if (r >= 0)
		*ret = p.estimate;
	return r;
}

int gcode_compare(const plan_t *plan, const machine_t *m, const gcode_options_t *o,
		  const struct order_options *order, gcode_comparison_t *ret, char *err, size_t errsz)
{
	_cleanup_plan_ plan_t serp, tsp;
	plan_init(&serp);
	plan_init(&tsp);
	if (plan_copy(&serp, plan) < 0 || plan_copy(&tsp, plan) < 0)
		return -ENOMEM;
	order_options_t oo = *order;
	order_options_for_machine(&oo, m);
	oo.method = ORDER_SERPENTINE;
	int r = order_plan(&serp, &oo, NULL, err, errsz);
	gcode_comparison_t c = { .reordered = strcmp(plan->order, "tsp") != 0 };
	oo.method = ORDER_TSP;
	if (r >= 0 && c.reordered)
		r = order_plan(&tsp, &oo, NULL, err, errsz);
	if (r >= 0)
		r = estimate_with(plan, m, *o, true, &c.naive, err, errsz);
	if (r >= 0)
		r = estimate_with(&serp, m, *o, true, &c.paper, err, errsz);
	if (r >= 0)
		r = estimate_with(&tsp, m, *o, false, &c.pitmill, err, errsz);
	if (r < 0)
		return r;
	double feed = (o->plunge_feed > 0 ? o->plunge_feed : plan->plunge_feed) / 60.0;
	for (size_t i = 0; i < plan->n_pits; i++)
		if (plan->pits[i].depth >= GCODE_MIN_DEPTH)
			c.floor.cutting_s += plan->pits[i].depth / feed;
	c.floor.total_s = c.floor.cutting_s;
	*ret = c;
	return 0;
}
