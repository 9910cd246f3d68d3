/*
 * estimate.c — machine time of a program, computed the way GRBL 1.1's
 * planner and stepper execute it (see estimate.h for the model), and the
 * small G-code interpreter that turns a program into moves.
 *
 * The interpreter reads what pitmill emits in any dialect and the plain
 * subset other tools write: G0 G1 G4, G17 G20 G21 G40 G49 G54–G59 G61 G64
 * G90 G91 G94, canned cycles G80–G83 with G98/G99 (absolute mode only),
 * M0–M9 M30, and the words N F S P Q R X Y Z T. Anything else is refused by
 * line, because silently ignoring an arc or a G28 would make the estimate a
 * guess.
 */
#include "planner/output/estimate.h"
#include "planner/errmsg.h"
#include "common/macro.h"

#include <ctype.h>
#include <float.h>
#include <math.h>
#include <string.h>

/* GRBL's limit_value_by_axis_maximum(): the largest vector quantity along
 * `unit` that keeps every axis within its own limit. */
static double limit_by_axes(const double limit[3], const double unit[3])
{
	double v = INFINITY;
	for (int a = 0; a < 3; a++)
		if (fabs(unit[a]) > 1e-12)
			v = MIN(v, limit[a] / fabs(unit[a]));
	return v;
}

static void axis_limits_mm_s(const machine_t *m, double rate[3])
{
	for (int a = 0; a < 3; a++)
		rate[a] = m->max_rate[a] / 60.0;
}

/* A trapezoid: accelerate from v0 to vmax, cruise, decelerate to v1. If the
 * move is too short to reach vmax, the peak v_p meets both ramps:
 * v_p² = a·d + (v0² + v1²)/2. */
double estimate_profile_time(double d, double v0, double v1, double vmax, double a)
{
	if (d <= 0)
		return 0;
	double d_acc = (vmax * vmax - v0 * v0) / (2 * a);
	double d_dec = (vmax * vmax - v1 * v1) / (2 * a);
	if (d_acc + d_dec <= d)
		return (vmax - v0) / a + (vmax - v1) / a + (d - d_acc - d_dec) / vmax;
	double vp = sqrt(a * d + 0.5 * (v0 * v0 + v1 * v1));
	return (vp - v0) / a + (vp - v1) / a;
}

double estimate_rapid_time(const machine_t *m, const double delta[3])
{
	double d = sqrt(delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]);
	if (d <= 0)
		return 0;
	/* limit_by_axes() with the unit vector delta/d, one division per axis */
	double vmax = INFINITY, a = INFINITY;
	for (int k = 0; k < 3; k++) {
		double c = fabs(delta[k]);
		if (c > 1e-12 * d) {
			vmax = MIN(vmax, m->max_rate[k] / 60.0 / c);
			a = MIN(a, m->accel[k] / c);
		}
	}
	vmax *= d;
	a *= d;
	/* from rest to rest: the triangle 2·sqrt(d/a) if vmax is never reached */
	return d * a < vmax * vmax ? 2 * sqrt(d / a) : d / vmax + vmax / a;
}

/* One motion block as the planner sees it. */
struct block {
	double d, unit[3], vmax, a;
	double v_entry_max2;     /* junction limit, squared */
	double v_entry;
	const move_t *move;
	double from[3];
};

/* GRBL 1.1 planner.c: the junction between two blocks is taken at the speed
 * of a circular arc of deviation $11 tangent to both, with the acceleration
 * limited along the direction of the change of velocity. cos θ near 1 is a
 * reversal (stop); near -1 a straight line (no limit but the cruise speeds). */
static double junction_speed2(const machine_t *m, const struct block *prev, const struct block *cur)
{
	double cos_theta = 0;
	for (int a = 0; a < 3; a++)
		cos_theta -= prev->unit[a] * cur->unit[a];
	double limit;
	if (cos_theta > 0.999999)
		limit = 0;
	else if (cos_theta < -0.999999)
		limit = INFINITY;
	else {
		double ju[3], norm = 0;
		for (int a = 0; a < 3; a++) {
			ju[a] = cur->unit[a] - prev->unit[a];
			norm += ju[a] * ju[a];
		}
		norm = sqrt(norm);
		for (int a = 0; a < 3; a++)
			ju[a] /= norm;
		double accel = limit_by_axes(m->accel, ju);
		double sin_half = sqrt(0.5 * (1.0 - cos_theta));
		limit = accel * m->junction_deviation * sin_half / (1.0 - sin_half);
	}
	return MIN(limit, MIN(prev->vmax * prev->vmax, cur->vmax * cur->vmax));
}

/* Plans a run of blocks between two stops (backward then forward pass, as
 * GRBL's planner_recalculate does with a buffer that holds the whole run),
 * then adds each block's profile time to its category. */
static void time_run(struct block *b, size_t n, estimate_t *e)
{
	if (!n)
		return;
	/* backward: each entry may be no faster than stopping by the end allows */
	double next_entry2 = 0;
	for (size_t i = n; i-- > 0;) {
		double v2 = MIN(b[i].v_entry_max2, next_entry2 + 2 * b[i].a * b[i].d);
		b[i].v_entry = sqrt(v2);
		next_entry2 = v2;
	}
	/* forward: nor faster than accelerating from the start allows */
	b[0].v_entry = 0;
	for (size_t i = 1; i < n; i++) {
		double reach2 = b[i - 1].v_entry * b[i - 1].v_entry + 2 * b[i - 1].a * b[i - 1].d;
		b[i].v_entry = MIN(b[i].v_entry, sqrt(reach2));
	}
	for (size_t i = 0; i < n; i++) {
		double exit = i + 1 < n ? b[i + 1].v_entry : 0;
		double t = estimate_profile_time(b[i].d, b[i].v_entry, exit, b[i].vmax, b[i].a);
		const move_t *mv = b[i].move;
		double dxy = hypot(mv->to[0] - b[i].from[0], mv->to[1] - b[i].from[1]);
		if (mv->kind == MOVE_FEED)
			e->cutting_s += t;
		else if (dxy > 1e-9) {
			e->travel_s += t;
			e->travel_mm += dxy;
		} else
			e->retract_s += t;
	}
}

int estimate_moves(const machine_t *m, const double start[3], const move_t *moves, size_t n,
		   estimate_t *ret)
{
	estimate_t e = { 0 };
	_cleanup_free_ struct block *run = malloc((n ? n : 1) * sizeof *run);
	if (!run)
		return -ENOMEM;
	size_t nrun = 0;
	double pos[3] = { start[0], start[1], start[2] }, rate[3];
	axis_limits_mm_s(m, rate);

	for (size_t i = 0; i < n; i++) {
		const move_t *mv = &moves[i];
		if (mv->kind == MOVE_DWELL) {
			time_run(run, nrun, &e);
			nrun = 0;
			e.dwell_s += mv->dwell;
			continue;
		}
		struct block *b = &run[nrun];
		double d2 = 0;
		for (int a = 0; a < 3; a++) {
			b->unit[a] = mv->to[a] - pos[a];
			d2 += b->unit[a] * b->unit[a];
		}
		if (d2 < 1e-18)
			continue; /* GRBL drops zero-length blocks */
		b->d = sqrt(d2);
		for (int a = 0; a < 3; a++)
			b->unit[a] /= b->d;
		b->vmax = limit_by_axes(rate, b->unit);
		if (mv->kind == MOVE_FEED)
			b->vmax = MIN(b->vmax, mv->feed / 60.0);
		b->a = limit_by_axes(m->accel, b->unit);
		b->v_entry_max2 = nrun ? junction_speed2(m, &run[nrun - 1], b) : 0;
		b->move = mv;
		memcpy(b->from, pos, sizeof pos);
		memcpy(pos, mv->to, sizeof pos);
		nrun++;
	}
	time_run(run, nrun, &e);
	e.total_s = e.cutting_s + e.retract_s + e.travel_s + e.dwell_s;
	e.n_moves = n;
	*ret = e;
	return 0;
}

void motion_free(motion_t *mo)
{
	free(mo->moves);
	mo->moves = NULL;
	mo->n = mo->cap = 0;
}

int motion_add(motion_t *mo, move_kind_t kind, double x, double y, double z, double feed, double dwell)
{
	if (mo->n == mo->cap) {
		size_t cap = mo->cap ? 2 * mo->cap : 1024;
		move_t *p = realloc(mo->moves, cap * sizeof *p);
		if (!p)
			return -ENOMEM;
		mo->moves = p;
		mo->cap = cap;
	}
	mo->moves[mo->n++] = (move_t){ .kind = kind, .to = { x, y, z }, .feed = feed, .dwell = dwell };
	if (kind != MOVE_DWELL) {
		mo->pos[0] = x;
		mo->pos[1] = y;
		mo->pos[2] = z;
	}
	return 0;
}

size_t estimate_peck_levels(double r, double bottom, double peck, double *levels, size_t max)
{
	size_t n = 0;
	for (double depth = r - peck; depth > bottom; depth -= peck, n++)
		if (n < max)
			levels[n] = depth;
	if (n < max)
		levels[n] = bottom;
	return n + 1;
}

/* ---------------------------------------------------------------- interpreter */

struct interp {
	motion_t *mo;
	double unit;        /* mm per program unit */
	bool incremental;
	int motion;         /* 0, 1, 81, 82, 83, or -1 after G80 */
	bool retract_r;     /* G99 */
	double feed, r, q, p;
};

struct words {
	bool has[26];
	double v[26];
	int g[8], ng;
	int m[4], nm;
};

#define W(c) ((c) - 'A')

static int parse_line(const char *s, size_t len, int lineno, struct words *w, char *err, size_t errsz)
{
	memset(w, 0, sizeof *w);
	size_t i = 0;
	int depth = 0;
	while (i < len) {
		char c = s[i];
		if (depth) {
			depth -= c == ')';
			i++;
			continue;
		}
		if (c == '(') {
			depth = 1;
			i++;
			continue;
		}
		if (c == ';')
			break;
		if (isspace((unsigned char)c) || c == '%' || (c == '/' && i == 0)) {
			i++;
			continue;
		}
		char letter = (char)toupper((unsigned char)c), quoted[8];
		if (letter < 'A' || letter > 'Z')
			return errmsg(err, errsz, -EINVAL, "line %d: unexpected '%s'", lineno,
				      errmsg_quote(quoted, sizeof quoted, &c, 1));
		if (!strchr("GMNXYZFSPQRT", letter))
			return errmsg(err, errsz, -EINVAL, "line %d: word '%c' is not supported by the estimator "
				    "(supported: G M N X Y Z F S P Q R T)", lineno, letter);
		char num[64];
		size_t k = 0;
		for (i++; i < len && k + 1 < sizeof num && (isdigit((unsigned char)s[i]) || strchr("+-. ", s[i])); i++)
			if (s[i] != ' ')
				num[k++] = s[i];
		num[k] = 0;
		char *end;
		double v = strtod(num, &end);
		if (!k || *end || !isfinite(v))
			return errmsg(err, errsz, -EINVAL, "line %d: '%c' needs a number", lineno, letter);
		if (letter == 'G' || letter == 'M') {
			int code = (int)lround(v * 10);
			if (letter == 'G' && code == 382) /* G38.2, the probe: kept as 382 */
				code = 3820;
			if (code % 10)
				return errmsg(err, errsz, -EINVAL, "line %d: %c%g is not supported by the estimator", lineno, letter, v);
			if (letter == 'G' && w->ng < (int)ARRAY_SIZE(w->g))
				w->g[w->ng++] = code / 10;
			else if (letter == 'M' && w->nm < (int)ARRAY_SIZE(w->m))
				w->m[w->nm++] = code / 10;
			else
				return errmsg(err, errsz, -EINVAL, "line %d: too many %c words", lineno, letter);
			continue;
		}
		if (w->has[W(letter)])
			return errmsg(err, errsz, -EINVAL, "line %d: word '%c' appears twice", lineno, letter);
		w->has[W(letter)] = true;
		w->v[W(letter)] = v;
	}
	if (depth)
		return errmsg(err, errsz, -EINVAL, "line %d: unclosed '(' comment", lineno);
	return 0;
}

/* One canned-cycle hole, as LinuxCNC's rs274ngc expands it: up to R if below
 * it, across at the current height, down to R, feed (and peck) to the
 * bottom, dwell for G82, out to R (G99) or the height the cycle began at (G98). */
static int run_cycle(struct interp *in, double x, double y, double bottom)
{
	motion_t *mo = in->mo;
	double old_z = mo->pos[2], r = in->r;
	double clear = in->retract_r ? r : MAX(old_z, r);
	int ret = 0;
	if (mo->pos[2] < r)
		ret = motion_add(mo, MOVE_RAPID, mo->pos[0], mo->pos[1], r, 0, 0);
	double z = mo->pos[2];
	if (!ret)
		ret = motion_add(mo, MOVE_RAPID, x, y, z, 0, 0);
	if (!ret)
		ret = motion_add(mo, MOVE_RAPID, x, y, r, 0, 0);
	if (ret)
		return ret;
	if (in->motion == 83) {
		size_t n = estimate_peck_levels(r, bottom, in->q, NULL, 0);
		_cleanup_free_ double *level = malloc(n * sizeof *level);
		if (!level)
			return -ENOMEM;
		estimate_peck_levels(r, bottom, in->q, level, n);
		for (size_t i = 0; i + 1 < n && !ret; i++) {
			ret = motion_add(mo, MOVE_FEED, x, y, level[i], in->feed, 0);
			if (!ret)
				ret = motion_add(mo, MOVE_RAPID, x, y, r, 0, 0);
			if (!ret)
				ret = motion_add(mo, MOVE_RAPID, x, y, level[i] + PECK_RAPID_BACK_MM, 0, 0);
		}
	}
	if (!ret)
		ret = motion_add(mo, MOVE_FEED, x, y, bottom, in->feed, 0);
	if (!ret && in->motion == 82)
		ret = motion_add(mo, MOVE_DWELL, 0, 0, 0, 0, in->p);
	if (!ret)
		ret = motion_add(mo, MOVE_RAPID, x, y, clear, 0, 0);
	return ret;
}

static int exec_line(struct interp *in, const struct words *w, int lineno, char *err, size_t errsz)
{
	int motion = -2; /* none on this line */
	bool dwell = false, g64 = false;
	for (int i = 0; i < w->ng; i++) {
		int g = w->g[i];
		switch (g) {
		case 0: case 1: case 81: case 82: case 83: case 382: motion = g; break;
		case 80: motion = -1; break;
		case 4: dwell = true; break;
		case 20: in->unit = 25.4; break;
		case 21: in->unit = 1.0; break;
		case 90: in->incremental = false; break;
		case 91: in->incremental = true; break;
		case 98: in->retract_r = false; break;
		case 99: in->retract_r = true; break;
		case 64: g64 = true; break;
		case 17: case 40: case 49: case 54: case 55: case 56: case 57: case 58: case 59:
		case 61: case 94: break;
		default:
			return errmsg(err, errsz, -EINVAL, "line %d: G%d is not supported by the estimator", lineno, g);
		}
	}
	for (int i = 0; i < w->nm; i++) {
		int m = w->m[i];
		if (m > 9 && m != 30)
			return errmsg(err, errsz, -EINVAL, "line %d: M%d is not supported by the estimator", lineno, m);
	}
	const double u = in->unit;
	if (w->has[W('F')]) {
		if (w->v[W('F')] <= 0)
			return errmsg(err, errsz, -EINVAL, "line %d: F must be positive", lineno);
		in->feed = w->v[W('F')] * u;
	}
	if (w->has[W('R')])
		in->r = w->v[W('R')] * u;
	if (w->has[W('Q')])
		in->q = w->v[W('Q')] * u;
	if (w->has[W('P')] && !g64)
		in->p = w->v[W('P')];
	if (dwell) {
		if (!w->has[W('P')] || w->v[W('P')] < 0)
			return errmsg(err, errsz, -EINVAL, "line %d: G4 needs P (seconds, >= 0)", lineno);
		return motion_add(in->mo, MOVE_DWELL, 0, 0, 0, 0, w->v[W('P')]);
	}
	const int previous_motion = in->motion;
	if (motion != -2)
		in->motion = motion;
	bool axes = w->has[W('X')] || w->has[W('Y')] || w->has[W('Z')];
	if (!axes)
		return 0;
	if (in->motion < 0)
		return errmsg(err, errsz, -EINVAL, "line %d: axis words after G80 with no motion mode", lineno);

	double to[3];
	const char letters[3] = { 'X', 'Y', 'Z' };
	for (int a = 0; a < 3; a++) {
		bool has = w->has[W(letters[a])];
		double v = w->v[W(letters[a])] * u;
		to[a] = !has ? in->mo->pos[a] : in->incremental ? in->mo->pos[a] + v : v;
	}
	if (in->motion == 0)
		return motion_add(in->mo, MOVE_RAPID, to[0], to[1], to[2], 0, 0);
	/* A probe (G38.2) stops at contact, at the latest at its target: timed
	 * as a feed to the target, its time is an upper bound. */
	if (in->motion == 1 || in->motion == 382) {
		if (in->feed <= 0)
			return errmsg(err, errsz, -EINVAL, "line %d: G%s with no feed rate (F)", lineno,
				      in->motion == 1 ? "1" : "38.2");
		return motion_add(in->mo, MOVE_FEED, to[0], to[1], to[2], in->feed, 0);
	}
	/* canned cycles */
	if (in->incremental)
		return errmsg(err, errsz, -EINVAL, "line %d: canned cycles in G91 are not supported by the estimator", lineno);
	if (in->feed <= 0)
		return errmsg(err, errsz, -EINVAL, "line %d: G%d with no feed rate (F)", lineno, in->motion);
	/* R carries over only to the further holes of the same cycle, as in rs274ngc */
	if (!w->has[W('R')] && previous_motion != in->motion)
		return errmsg(err, errsz, -EINVAL, "line %d: G%d starts a cycle with no R (the retract plane)", lineno,
			      in->motion);
	if (in->r < to[2])
		return errmsg(err, errsz, -EINVAL, "line %d: R %.4f lies below the bottom Z %.4f", lineno, in->r, to[2]);
	if (in->motion == 83 && (in->q <= 0 || (in->r - to[2]) / in->q > ESTIMATE_MAX_PECKS))
		return errmsg(err, errsz, -EINVAL, "line %d: G83 needs a positive Q (peck depth) of at most %d pecks", lineno,
			    ESTIMATE_MAX_PECKS);
	return run_cycle(in, to[0], to[1], to[2]);
}

int estimate_parse_gcode(const char *text, size_t len, const double start[3], motion_t *ret,
			 char *err, size_t errsz)
{
	motion_t mo = { .pos = { start[0], start[1], start[2] } };
	struct interp in = { .mo = &mo, .unit = 1.0, .motion = -1, .retract_r = false };
	int lineno = 0;
	for (size_t i = 0; i < len;) {
		size_t e = i;
		while (e < len && text[e] != '\n')
			e++;
		lineno++;
		struct words w;
		int r = parse_line(text + i, e - i, lineno, &w, err, errsz);
		if (r >= 0)
			r = exec_line(&in, &w, lineno, err, errsz);
		if (r < 0) {
			motion_free(&mo);
			return r;
		}
		i = e + 1;
	}
	*ret = mo;
	return 0;
}

int estimate_gcode(const machine_t *m, const char *text, size_t len, const double start[3],
		   estimate_t *ret, char *err, size_t errsz)
{
	motion_t mo = { 0 };
	int r = estimate_parse_gcode(text, len, start, &mo, err, errsz);
	if (r < 0)
		return r;
	r = estimate_moves(m, start, mo.moves, mo.n, ret);
	motion_free(&mo);
	if (r >= 0 && !(ret->total_s >= 0 && ret->total_s <= ESTIMATE_MAX_S))
		return errmsg(err, errsz, -ERANGE, "the program's time on machine '%s' comes out as %g s, not a time "
			      "(more than %g s or not a number); are its max_rate and accel settings real?", m->name,
			      ret->total_s, ESTIMATE_MAX_S);
	return r;
}
