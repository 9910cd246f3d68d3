/*
 * order.c — the drilling order (see order.h for what and why).
 *
 * The search works on a cycle of n + 2 nodes: the n pits, the start position
 * S and a dummy node D whose hops cost nothing. The edge S–D is never
 * removed, so reading the cycle from S away from D gives an open path that
 * starts at S and may end anywhere: 2-opt on a cycle, with its "reverse the
 * shorter side" trick, then serves an open path with a fixed start.
 *
 * The tour is an array (tour[pos] = node, pos[node] = index). Every change is
 * a 2-opt move — remove edges (a,b) and (c,d), add (a,c) and (b,d) — made by
 * reversing whichever side of the cycle is shorter. A Lin–Kernighan step (a
 * chain of up to four 2-opt moves, tried on a light copy of the tour and
 * made only when it ends shorter), Or-opt (move a segment of 1–3 pits
 * elsewhere, either way round) and the double-bridge kick are sequences of
 * such moves, so undoing a rejected kick is replaying its moves backwards.
 *
 * The search numbers the pits along a Hilbert curve, which is also the
 * first tour, so nodes near each other in the plane sit near each other in
 * memory. Candidate lists hold each pit's k nearest pits (a uniform grid,
 * O(n) on the spacing-limited sets a plan holds), sorted by hop cost, with
 * the costs: a timed hop costs two square roots and divisions per axis. A queue of
 * nodes whose neighbourhood changed (don't-look bits) drives the local
 * search; a kick only wakes the nodes it touched, so each kick costs time
 * proportional to its neighbourhood, not to n.
 */
#include "planner/order/order.h"
#include "planner/output/estimate.h"
#include "planner/errmsg.h"
#include "common/macro.h"

#include <jansson.h>
#include <math.h>
#include <stdbool.h>
#include <string.h>
#include <time.h>

#define K_NEIGHBOURS 8
#define KICK_SEGMENT 50      /* longest segment a local double bridge swaps */
#define EPS 1e-10
#define NONE UINT32_MAX

static const char *const method_names[] = { [ORDER_NONE] = "none", [ORDER_SERPENTINE] = "serpentine",
					    [ORDER_TSP] = "tsp" };

int order_method_from_string(const char *s, order_method_t *ret)
{
	for (size_t i = 0; i < ARRAY_SIZE(method_names); i++)
		if (!strcmp(s, method_names[i])) {
			*ret = (order_method_t)i;
			return 0;
		}
	return -EINVAL;
}

const char *order_method_to_string(order_method_t m)
{
	return (size_t)m < ARRAY_SIZE(method_names) ? method_names[m] : "?";
}

int order_cost_from_string(const char *s, order_cost_t *ret)
{
	if (!strcmp(s, "time"))
		*ret = ORDER_COST_TIME;
	else if (!strcmp(s, "distance"))
		*ret = ORDER_COST_DISTANCE;
	else
		return -EINVAL;
	return 0;
}

const char *order_cost_to_string(order_cost_t c)
{
	return c == ORDER_COST_TIME ? "time" : c == ORDER_COST_DISTANCE ? "distance" : "?";
}

void order_options_init(order_options_t *o)
{
	*o = (order_options_t){ .method = ORDER_TSP, .cost = ORDER_COST_TIME, .max_kicks = ORDER_DEFAULT_KICKS, .seed = 1 };
}

void order_options_for_machine(order_options_t *o, const machine_t *m)
{
	double start[3];
	machine_start_on_plate(m, start);
	o->start[0] = start[0];
	o->start[1] = start[1];
	o->machine = m;
}

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static uint64_t next_random(uint64_t *s)
{
	uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
	z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
	z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
	return z ^ (z >> 31);
}

/* ---------------------------------------------------------------- k nearest neighbours */

/* Points bucketed into square cells of about two points each. */
struct grid {
	double x0, y0, cell;
	size_t nx, ny;
	uint32_t *first, *items;   /* items of cell c: items[first[c] .. first[c+1]) */
};

static void grid_free(struct grid *g)
{
	free(g->first);
	free(g->items);
}

static size_t grid_coord(double v, double v0, double cell, size_t n)
{
	double c = floor((v - v0) / cell);
	return c < 0 ? 0 : c >= (double)n ? n - 1 : (size_t)c;
}

static int grid_build(struct grid *g, const double *xy, size_t n)
{
	double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
	for (size_t i = 0; i < n; i++) {
		x0 = MIN(x0, xy[2 * i]), x1 = MAX(x1, xy[2 * i]);
		y0 = MIN(y0, xy[2 * i + 1]), y1 = MAX(y1, xy[2 * i + 1]);
	}
	double w = MAX(x1 - x0, 1e-9), h = MAX(y1 - y0, 1e-9);
	g->cell = MAX(sqrt(2.0 * w * h / (double)n), 1e-9);
	g->x0 = x0, g->y0 = y0;
	g->nx = MIN((size_t)(w / g->cell) + 1, (size_t)4096);
	g->ny = MIN((size_t)(h / g->cell) + 1, (size_t)4096);
	g->cell = MAX(w / (double)g->nx, h / (double)g->ny) * (1 + 1e-12);
	g->first = calloc(g->nx * g->ny + 1, sizeof *g->first);
	g->items = malloc(n * sizeof *g->items);
	if (!g->first || !g->items)
		return -ENOMEM;
	for (size_t i = 0; i < n; i++) {
		size_t c = grid_coord(xy[2 * i + 1], y0, g->cell, g->ny) * g->nx + grid_coord(xy[2 * i], x0, g->cell, g->nx);
		g->first[c + 1]++;
	}
	for (size_t c = 0; c < g->nx * g->ny; c++)
		g->first[c + 1] += g->first[c];
	_cleanup_free_ uint32_t *fill = malloc(g->nx * g->ny * sizeof *fill);
	if (!fill)
		return -ENOMEM;
	memcpy(fill, g->first, g->nx * g->ny * sizeof *fill);
	for (size_t i = 0; i < n; i++) {
		size_t c = grid_coord(xy[2 * i + 1], y0, g->cell, g->ny) * g->nx + grid_coord(xy[2 * i], x0, g->cell, g->nx);
		g->items[fill[c]++] = (uint32_t)i;
	}
	return 0;
}

/* The k nearest points of (x, y) other than `self`, nearest first, by
 * growing rings of cells until the ring's inner distance passes the k-th. */
static size_t grid_nearest(const struct grid *g, const double *xy, double x, double y, uint32_t self, size_t k,
			   uint32_t *out, double *dist)
{
	size_t found = 0;
	long cx = (long)grid_coord(x, g->x0, g->cell, g->nx), cy = (long)grid_coord(y, g->y0, g->cell, g->ny);
	long rmax = (long)MAX(g->nx, g->ny);
	for (long r = 0; r <= rmax; r++) {
		for (long j = cy - r; j <= cy + r; j++) {
			if (j < 0 || j >= (long)g->ny)
				continue;
			long step = (j == cy - r || j == cy + r) ? 1 : 2 * r;
			for (long i = cx - r; i <= cx + r; i += step) {
				if (i < 0 || i >= (long)g->nx)
					continue;
				size_t c = (size_t)j * g->nx + (size_t)i;
				for (uint32_t q = g->first[c]; q < g->first[c + 1]; q++) {
					uint32_t p = g->items[q];
					if (p == self)
						continue;
					double d = hypot(xy[2 * p] - x, xy[2 * p + 1] - y);
					if (found == k && d >= dist[k - 1])
						continue;
					size_t at = found < k ? found++ : k - 1;
					while (at > 0 && dist[at - 1] > d) {
						dist[at] = dist[at - 1];
						out[at] = out[at - 1];
						at--;
					}
					dist[at] = d;
					out[at] = p;
				}
			}
		}
		if (found == k && dist[k - 1] <= (double)r * g->cell)
			break;
	}
	return found;
}

int order_two_nn_bound(const double *xy, size_t n, double *ret)
{
	if (n < 3) {
		*ret = n == 2 ? 2 * hypot(xy[0] - xy[2], xy[1] - xy[3]) / 2 : 0;
		return 0;
	}
	struct grid g = { 0 };
	int r = grid_build(&g, xy, n);
	double sum = 0;
	for (size_t i = 0; r >= 0 && i < n; i++) {
		uint32_t nb[2];
		double d[2];
		grid_nearest(&g, xy, xy[2 * i], xy[2 * i + 1], (uint32_t)i, 2, nb, d);
		sum += 0.5 * (d[0] + d[1]);
	}
	grid_free(&g);
	*ret = sum;
	return r;
}

double order_path_length(const double *xy, const size_t *perm, size_t n)
{
	double len = 0;
	for (size_t i = 1; i < n; i++)
		len += hypot(xy[2 * perm[i]] - xy[2 * perm[i - 1]], xy[2 * perm[i] + 1] - xy[2 * perm[i - 1] + 1]);
	return len;
}

/* ---------------------------------------------------------------- the search */

struct tour_move { uint32_t a, b, c, d; };

struct tsp {
	size_t n;                /* nodes: pits 0..n-3, S = n-2, D = n-1 */
	uint32_t start, dummy;
	const double *xy;        /* of the pits and S */
	const machine_t *machine;
	uint32_t *tour, *pos;
	uint32_t *cand;          /* K_NEIGHBOURS per node; NONE pads */
	double *cand_cost;       /* the hop cost to each candidate, computed once */
	uint32_t *queue;
	size_t q_head, q_len;
	bool *queued;
	struct tour_move *log;        /* moves since the last kick, to undo it */
	size_t n_log, cap_log;
	bool logging;
	double stop_at;               /* CLOCK_MONOTONIC s; 0: the local search runs to its end */
	int r;
};

static double cost(const struct tsp *t, uint32_t a, uint32_t b)
{
	if (a == t->dummy || b == t->dummy)
		return 0;
	double dx = t->xy[2 * b] - t->xy[2 * a], dy = t->xy[2 * b + 1] - t->xy[2 * a + 1];
	if (t->machine)
		return estimate_rapid_time(t->machine, (const double[3]){ dx, dy, 0 });
	return sqrt(dx * dx + dy * dy);
}

static uint32_t succ(const struct tsp *t, uint32_t v)
{
	size_t p = t->pos[v] + 1;
	return t->tour[p == t->n ? 0 : p];
}

static uint32_t pred(const struct tsp *t, uint32_t v)
{
	size_t p = t->pos[v];
	return t->tour[p == 0 ? t->n - 1 : p - 1];
}

static bool fixed_edge(const struct tsp *t, uint32_t a, uint32_t b)
{
	return (a == t->start && b == t->dummy) || (a == t->dummy && b == t->start);
}

static void push(struct tsp *t, uint32_t v)
{
	if (t->queued[v])
		return;
	t->queued[v] = true;
	t->queue[(t->q_head + t->q_len++) % t->n] = v;
}

static uint32_t pop(struct tsp *t)
{
	uint32_t v = t->queue[t->q_head];
	t->q_head = (t->q_head + 1) % t->n;
	t->q_len--;
	t->queued[v] = false;
	return v;
}

/* Reverses the path from a forward to b, or the rest of the cycle, whichever
 * is shorter: both leave the same cycle. */
static void reverse_path(struct tsp *t, uint32_t a, uint32_t b)
{
	size_t n = t->n, i = t->pos[a], j = t->pos[b];
	size_t len = (j + n - i) % n + 1;
	if (2 * len > n) {
		i = (j + 1) % n;
		j = (t->pos[a] + n - 1) % n;
		len = n - len;
	}
	for (size_t s = 0; s < len / 2; s++) {
		uint32_t vi = t->tour[i], vj = t->tour[j];
		t->tour[i] = vj, t->pos[vj] = (uint32_t)i;
		t->tour[j] = vi, t->pos[vi] = (uint32_t)j;
		i = i + 1 == n ? 0 : i + 1;
		j = j == 0 ? n - 1 : j - 1;
	}
}

/* Removes (a,b) and (c,d), adds (a,c) and (b,d); b follows a as d follows c. */
static void two_opt_move(struct tsp *t, uint32_t a, uint32_t b, uint32_t c, uint32_t d)
{
	if (succ(t, a) == b)
		reverse_path(t, b, c);
	else
		reverse_path(t, a, d);
	if (!t->logging)
		return;
	if (t->n_log == t->cap_log) {
		size_t cap = t->cap_log ? 2 * t->cap_log : 256;
		struct tour_move *p = realloc(t->log, cap * sizeof *p);
		if (!p) {
			t->r = -ENOMEM;
			return;
		}
		t->log = p, t->cap_log = cap;
	}
	t->log[t->n_log++] = (struct tour_move){ a, b, c, d };
}

static void undo_log(struct tsp *t)
{
	bool was = t->logging;
	t->logging = false;
	while (t->n_log > 0) {
		struct tour_move m = t->log[--t->n_log];
		two_opt_move(t, m.a, m.c, m.b, m.d);
	}
	t->logging = was;
}

/* ---------------------------------------------------------------- Lin–Kernighan */

/* A Lin–Kernighan step is a chain of 2-opt moves, each closing the path
 * the last one opened, and is tried without touching the tour: the chain's
 * tour is a short list of runs of the array, each read forwards or
 * backwards, so the neighbours of a node on it cost a scan of a few runs
 * rather than an O(n) reversal per tentative flip. Only a chain that ends
 * shorter is made, by replaying its moves on the array.
 *
 * The chain goes on only while what it removed outweighs what it added (the
 * gain criterion), so it stays among short edges; four levels with 5, 3, 2
 * and 1 candidates each (the most promising first) served best of the depths
 * and breadths measured (BENCHMARKS.md, "Order"). */
#define LK_DEPTH 4
#define LK_RUNS (2 * LK_DEPTH + 2)   /* each tentative move splits at most two runs */

struct run { uint32_t lo, hi; bool backwards; };   /* array positions lo..hi */

struct chain_tour {
	struct run run[LK_RUNS];
	size_t n_runs;
	bool mirrored;            /* successor and predecessor swapped */
};

static uint32_t run_first(const struct tsp *t, const struct run *r)
{
	return t->tour[r->backwards ? r->hi : r->lo];
}

static size_t run_of(const struct chain_tour *c, uint32_t p)
{
	size_t i = 0;
	while (p < c->run[i].lo || p > c->run[i].hi)
		i++;
	return i;
}

static uint32_t chain_step(const struct tsp *t, const struct chain_tour *c, uint32_t v, bool forward)
{
	uint32_t p = t->pos[v];
	size_t i = run_of(c, p);
	const struct run *r = &c->run[i];
	if (forward != r->backwards ? p < r->hi : p > r->lo)
		return t->tour[forward != r->backwards ? p + 1 : p - 1];
	if (forward) {
		const struct run *next = &c->run[(i + 1) % c->n_runs];
		return run_first(t, next);
	}
	const struct run *prev = &c->run[(i + c->n_runs - 1) % c->n_runs];
	return t->tour[prev->backwards ? prev->lo : prev->hi];
}

static uint32_t chain_succ(const struct tsp *t, const struct chain_tour *c, uint32_t v)
{
	return chain_step(t, c, v, !c->mirrored);
}

static uint32_t chain_pred(const struct tsp *t, const struct chain_tour *c, uint32_t v)
{
	return chain_step(t, c, v, c->mirrored);
}

/* Splits v's run so that v starts it (`at_start`) or ends it, as read. */
static void chain_split(const struct tsp *t, struct chain_tour *c, uint32_t v, bool at_start)
{
	uint32_t p = t->pos[v];
	size_t i = run_of(c, p);
	struct run r = c->run[i];
	bool first = r.backwards ? p == r.hi : p == r.lo, last = r.backwards ? p == r.lo : p == r.hi;
	if (at_start ? first : last)
		return;
	/* positions lo..cut-1 and cut..hi; read backwards, the high part comes first */
	uint32_t cut = at_start != r.backwards ? p : p + 1;
	struct run low = { r.lo, cut - 1, r.backwards }, high = { cut, r.hi, r.backwards };
	memmove(&c->run[i + 2], &c->run[i + 1], (c->n_runs - i - 1) * sizeof *c->run);
	c->run[i] = r.backwards ? high : low;
	c->run[i + 1] = r.backwards ? low : high;
	c->n_runs++;
}

/* The 2-opt move on the chain tour: reverses its path from a forward to b. */
static void chain_reverse(const struct tsp *t, struct chain_tour *c, uint32_t a, uint32_t b)
{
	if (c->mirrored) {
		uint32_t x = a;
		a = b, b = x;
	}
	chain_split(t, c, a, true);
	chain_split(t, c, b, false);
	size_t i = run_of(c, t->pos[a]), j = run_of(c, t->pos[b]);
	if (i > j) {   /* rotate the list so that the path does not wrap */
		struct run was[LK_RUNS];
		memcpy(was, c->run, c->n_runs * sizeof *was);
		for (size_t k = 0; k < c->n_runs; k++)
			c->run[k] = was[(k + i) % c->n_runs];
		j = (j + c->n_runs - i) % c->n_runs;
		i = 0;
	}
	for (size_t k = i; k <= j; k++)
		c->run[k].backwards = !c->run[k].backwards;
	for (; i < j; i++, j--) {
		struct run x = c->run[i];
		c->run[i] = c->run[j];
		c->run[j] = x;
	}
}

struct lk_step { uint32_t t3, t4; };

struct lk_search {
	uint32_t t1, t2;
	struct lk_step chain[LK_DEPTH], best[LK_DEPTH];
	size_t best_len;
	double best_gain;
};

static const size_t lk_breadth[LK_DEPTH] = { 5, 3, 2, 1 };   /* candidates tried per level */

/* The chain so far has removed (t1, t2), added and removed more, and left
 * the tour open between t1 and `last` = its successor; `gain` is what it
 * saved before closing. Extend it by joining `last` to a candidate t3 and
 * removing (t4, t3), t4 before t3, which a 2-opt move closes with (t4, t1). */
static void lk_extend(struct tsp *t, struct lk_search *s, const struct chain_tour *c, uint32_t last, double gain,
		      size_t depth)
{
	/* the candidates by what the step saves, c(t3,t4) - c(last,t3): Lin and Kernighan's look-ahead */
	struct { uint32_t t3, t4; double g1, saves; } step[K_NEIGHBOURS];
	size_t m = 0;
	for (size_t k = 0; k < K_NEIGHBOURS; k++) {
		uint32_t t3 = t->cand[(size_t)last * K_NEIGHBOURS + k];
		if (t3 == NONE)
			break;
		double joined = t->cand_cost[(size_t)last * K_NEIGHBOURS + k], g1 = gain - joined;
		if (g1 <= EPS)
			break;
		if (t3 == s->t1)
			continue;
		uint32_t t4 = chain_pred(t, c, t3);
		if (t4 == last || fixed_edge(t, t3, t4))
			continue;
		double saves = cost(t, t3, t4) - joined;
		size_t at = m++;
		for (; at > 0 && step[at - 1].saves < saves; at--)
			step[at] = step[at - 1];
		step[at].t3 = t3, step[at].t4 = t4, step[at].g1 = g1, step[at].saves = saves;
	}
	for (size_t k = 0; k < m && k < lk_breadth[depth]; k++) {
		uint32_t t3 = step[k].t3, t4 = step[k].t4;
		double g2 = step[k].g1 + cost(t, t3, t4), closed = g2 - cost(t, t4, s->t1);
		s->chain[depth] = (struct lk_step){ t3, t4 };
		if (closed > s->best_gain) {
			s->best_gain = closed;
			s->best_len = depth + 1;
			memcpy(s->best, s->chain, (depth + 1) * sizeof *s->best);
		}
		if (depth + 1 < LK_DEPTH) {
			struct chain_tour next = *c;
			chain_reverse(t, &next, last, t4);
			lk_extend(t, s, &next, t4, g2, depth + 1);
		}
		if (s->best_gain > EPS)
			return;
	}
}

static double try_lin_kernighan(struct tsp *t, uint32_t t1)
{
	if (t1 == t->dummy)
		return 0;
	for (int dir = 0; dir < 2; dir++) {
		struct chain_tour c = { .run = { { 0, (uint32_t)t->n - 1, false } }, .n_runs = 1, .mirrored = dir == 1 };
		struct lk_search s = { .t1 = t1, .t2 = chain_succ(t, &c, t1) };
		if (fixed_edge(t, t1, s.t2))
			continue;
		lk_extend(t, &s, &c, s.t2, cost(t, t1, s.t2), 0);
		if (s.best_gain <= EPS)
			continue;
		push(t, t1), push(t, s.t2);
		uint32_t last = s.t2;
		for (size_t i = 0; i < s.best_len; i++) {
			two_opt_move(t, t1, last, s.best[i].t4, s.best[i].t3);
			push(t, s.best[i].t3), push(t, s.best[i].t4);
			last = s.best[i].t4;
		}
		return s.best_gain;
	}
	return 0;
}

/* Moves the segment s1..s2 (forward, between p and n) between u and v
 * (v = succ u): u s1..s2 v when `keep`, else u s2..s1 v. */
static void or_move(struct tsp *t, uint32_t p, uint32_t s1, uint32_t s2, uint32_t n, uint32_t u, uint32_t v,
		    bool keep)
{
	two_opt_move(t, p, s1, u, v);   /* p u .. n s2..s1 v */
	two_opt_move(t, p, u, n, s2);   /* p n .. u s2..s1 v */
	if (keep)
		two_opt_move(t, u, s2, s1, v);
	push(t, p), push(t, n), push(t, s1), push(t, s2), push(t, u), push(t, v);
}

static double try_or_opt(struct tsp *t, uint32_t a)
{
	if (a == t->dummy || a == t->start || t->n < 8)
		return 0;
	for (int len = 1; len <= 3; len++)
		for (int end = 0; end < 2; end++) {
			uint32_t s1 = a, s2 = a;
			bool ok = true;
			for (int i = 1; i < len && ok; i++) {
				if (end)
					s1 = pred(t, s1);
				else
					s2 = succ(t, s2);
				ok = (end ? s1 : s2) != t->start && (end ? s1 : s2) != t->dummy;
			}
			if (!ok || (len == 1 && end))
				continue;
			uint32_t mid = len == 3 ? succ(t, s1) : s1;
			uint32_t p = pred(t, s1), n = succ(t, s2);
			double g_remove = cost(t, p, s1) + cost(t, s2, n) - cost(t, p, n);
			if (g_remove <= EPS)
				continue;
			for (int side = 0; side < 2; side++) {
				uint32_t x = side ? s2 : s1;
				for (size_t k = 0; k < K_NEIGHBOURS; k++) {
					uint32_t c = t->cand[(size_t)x * K_NEIGHBOURS + k];
					if (c == NONE || t->cand_cost[(size_t)x * K_NEIGHBOURS + k] >= g_remove)
						break;
					if (c == s1 || c == s2 || c == mid)
						continue;
					for (int dir = 0; dir < 2; dir++) {
						uint32_t e = dir ? pred(t, c) : succ(t, c);
						if (e == s1 || e == s2 || e == mid || fixed_edge(t, c, e))
							continue;
						uint32_t u = dir ? e : c, v = dir ? c : e;
						if (u == n || v == p)
							continue;
						double keep = cost(t, u, s1) + cost(t, s2, v);
						double flip = cost(t, u, s2) + cost(t, s1, v);
						double gain = g_remove + cost(t, u, v) - MIN(keep, flip);
						if (gain > EPS) {
							or_move(t, p, s1, s2, n, u, v, keep <= flip);
							return gain;
						}
					}
				}
			}
		}
	return 0;
}

static double local_search(struct tsp *t)
{
	double gained = 0;
	for (size_t pops = 1; t->q_len && t->r >= 0; pops++) {
		if (t->stop_at > 0 && pops % 1024 == 0 && now_s() >= t->stop_at)
			break;
		uint32_t a = pop(t);
		double g = try_lin_kernighan(t, a);
		if (g <= 0)
			g = try_or_opt(t, a);
		gained += g;
	}
	return gained;
}

/* A local double bridge: swap two adjacent short segments,
 * v [b1..b2] [c1..c2] d -> v [c1..c2] [b1..b2] d, as three 2-opt moves. */
static double kick(struct tsp *t, uint64_t *rng, uint32_t v)
{
	size_t n = t->n, lmax = MIN((size_t)KICK_SEGMENT, (n - 4) / 2);
	size_t l1 = 1 + next_random(rng) % lmax, l2 = 1 + next_random(rng) % lmax, p = t->pos[v];
	uint32_t b1 = t->tour[(p + 1) % n], b2 = t->tour[(p + l1) % n];
	uint32_t c1 = t->tour[(p + l1 + 1) % n], c2 = t->tour[(p + l1 + l2) % n];
	uint32_t d = t->tour[(p + l1 + l2 + 1) % n];
	if (fixed_edge(t, v, b1) || fixed_edge(t, b2, c1) || fixed_edge(t, c2, d))
		return NAN;
	double delta = cost(t, v, c1) + cost(t, c2, b1) + cost(t, b2, d) - cost(t, v, b1) - cost(t, b2, c1) -
		       cost(t, c2, d);
	two_opt_move(t, v, b1, c2, d);    /* v c2..c1 b2..b1 d */
	two_opt_move(t, v, c2, c1, b2);   /* v c1..c2 b2..b1 d */
	two_opt_move(t, c2, b2, b1, d);   /* v c1..c2 b1..b2 d */
	push(t, v), push(t, b1), push(t, b2), push(t, c1), push(t, c2), push(t, d);
	return delta;
}

/* Hilbert index of (x, y) on a 2^16 grid: points close on the curve are
 * close in the plane, which makes a construction that 2-opt finishes well. */
static uint64_t hilbert(uint32_t x, uint32_t y)
{
	uint64_t d = 0;
	for (uint32_t s = 1u << 15; s > 0; s >>= 1) {
		uint32_t rx = (x & s) > 0, ry = (y & s) > 0;
		d += (uint64_t)s * s * ((3 * rx) ^ ry);
		if (!ry) {
			if (rx) {
				x = s - 1 - x;
				y = s - 1 - y;
			}
			uint32_t tmp = x;
			x = y;
			y = tmp;
		}
	}
	return d;
}

struct keyed { uint64_t key; uint32_t id; };

static int cmp_keyed(const void *a, const void *b)
{
	const struct keyed *x = a, *y = b;
	return x->key < y->key ? -1 : x->key > y->key ? 1 : x->id < y->id ? -1 : x->id > y->id;
}

/* The pits' ids along the Hilbert curve through their bounding square. */
static int hilbert_order(const double *xy, size_t npits, uint32_t *order)
{
	double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
	for (size_t i = 0; i < npits; i++) {
		x0 = MIN(x0, xy[2 * i]), x1 = MAX(x1, xy[2 * i]);
		y0 = MIN(y0, xy[2 * i + 1]), y1 = MAX(y1, xy[2 * i + 1]);
	}
	double scale = 65535.0 / MAX(MAX(x1 - x0, y1 - y0), 1e-9);
	_cleanup_free_ struct keyed *k = malloc(npits * sizeof *k);
	if (!k)
		return -ENOMEM;
	for (size_t i = 0; i < npits; i++)
		k[i] = (struct keyed){ hilbert((uint32_t)((xy[2 * i] - x0) * scale), (uint32_t)((xy[2 * i + 1] - y0) * scale)),
				       (uint32_t)i };
	qsort(k, npits, sizeof *k, cmp_keyed);
	for (size_t i = 0; i < npits; i++)
		order[i] = k[i].id;
	return 0;
}

/* The search's pits are numbered along the curve, so the first tour is
 * S, 0, 1, .., D — or the curve run backwards if its far end is nearer S. */
static void build_initial(struct tsp *t, size_t npits)
{
	bool backwards = cost(t, t->start, (uint32_t)npits - 1) < cost(t, t->start, 0);
	t->tour[0] = t->start;
	for (size_t i = 0; i < npits; i++)
		t->tour[i + 1] = (uint32_t)(backwards ? npits - 1 - i : i);
	t->tour[npits + 1] = t->dummy;
	for (size_t i = 0; i < t->n; i++)
		t->pos[t->tour[i]] = (uint32_t)i;
}

/* Candidates sorted by hop cost, which is not distance when hops are timed;
 * the costs are kept for the search. */
static void sort_candidates(const struct tsp *t, uint32_t v)
{
	uint32_t *c = &t->cand[(size_t)v * K_NEIGHBOURS];
	double *w = &t->cand_cost[(size_t)v * K_NEIGHBOURS];
	size_t m = 0;
	while (m < K_NEIGHBOURS && c[m] != NONE) {
		w[m] = cost(t, v, c[m]);
		m++;
	}
	for (size_t i = 1; i < m; i++)
		for (size_t j = i; j > 0 && w[j - 1] > w[j]; j--) {
			double tw = w[j]; w[j] = w[j - 1]; w[j - 1] = tw;
			uint32_t tc = c[j]; c[j] = c[j - 1]; c[j - 1] = tc;
		}
}

/* Also adds up the 2-NN bound while the distances are at hand. */
static int build_candidates(struct tsp *t, size_t npits, double *bound)
{
	struct grid g = { 0 };
	int r = grid_build(&g, t->xy, npits);
	double dist[K_NEIGHBOURS];
	*bound = 0;
	for (size_t v = 0; r >= 0 && v <= npits; v++) {
		uint32_t *c = &t->cand[v * K_NEIGHBOURS];
		size_t m = grid_nearest(&g, t->xy, t->xy[2 * v], t->xy[2 * v + 1], (uint32_t)v, K_NEIGHBOURS, c, dist);
		if (v < npits && m >= 2)
			*bound += 0.5 * (dist[0] + dist[1]);
		for (; m < K_NEIGHBOURS; m++)
			c[m] = NONE;
		sort_candidates(t, (uint32_t)v);
	}
	for (size_t k = 0; k < K_NEIGHBOURS; k++)
		t->cand[(size_t)t->dummy * K_NEIGHBOURS + k] = NONE;
	grid_free(&g);
	return r;
}

static void tsp_free(struct tsp *t)
{
	free(t->tour);
	free(t->pos);
	free(t->cand);
	free(t->cand_cost);
	free(t->queue);
	free(t->queued);
	free(t->log);
}

/* `deadline` (CLOCK_MONOTONIC s, 0: none) is when order_points() must be
 * done, so the search stops early enough for what follows it: reading the
 * path out, its length and travel time, freeing. Those are O(n) passes,
 * cheaper than the O(n log n) construction, so the search keeps the time the
 * construction took in reserve — measured, so it scales with n and with
 * the load of the machine. The construction and the candidate lists always
 * run; past the deadline the local search stops where it is (every hop it
 * made shortened the path), and no kick starts. */
static int order_tsp(const double *xy_pits, size_t npits, const order_options_t *o, double deadline, size_t *perm,
		     order_report_t *rep)
{
	double built = now_s();
	_cleanup_free_ double *xy = malloc((npits + 1) * 2 * sizeof *xy);
	_cleanup_free_ uint32_t *pit_of = malloc(npits * sizeof *pit_of);   /* search node -> pit */
	if (!xy || !pit_of || hilbert_order(xy_pits, npits, pit_of) < 0)
		return -ENOMEM;
	/* nodes close on the curve are close in memory: the search's accesses
	 * stay in cache, which is most of its speed at 100k pits and more */
	for (size_t i = 0; i < npits; i++) {
		xy[2 * i] = xy_pits[2 * pit_of[i]];
		xy[2 * i + 1] = xy_pits[2 * pit_of[i] + 1];
	}
	xy[2 * npits] = o->start[0];
	xy[2 * npits + 1] = o->start[1];

	struct tsp t = {
		.n = npits + 2, .start = (uint32_t)npits, .dummy = (uint32_t)npits + 1, .xy = xy,
		.machine = o->cost == ORDER_COST_TIME ? o->machine : NULL,
	};
	t.tour = malloc(t.n * sizeof *t.tour);
	t.pos = malloc(t.n * sizeof *t.pos);
	t.cand = malloc(t.n * K_NEIGHBOURS * sizeof *t.cand);
	t.cand_cost = malloc(t.n * K_NEIGHBOURS * sizeof *t.cand_cost);
	t.queue = malloc(t.n * sizeof *t.queue);
	t.queued = calloc(t.n, sizeof *t.queued);
	int r = t.tour && t.pos && t.cand && t.cand_cost && t.queue && t.queued ? 0 : -ENOMEM;
	if (r >= 0)
		build_initial(&t, npits);
	double stop = deadline > 0 ? deadline - (now_s() - built) : 0;
	if (r >= 0)
		r = build_candidates(&t, npits, &rep->bound_mm);
	if (r >= 0) {
		for (size_t i = 0; i < t.n; i++)
			push(&t, t.tour[i]);
		t.stop_at = stop;
		local_search(&t);
		t.stop_at = 0; /* a kick's repair runs to its end: it is kept or undone whole */
		rep->cut_by_budget = t.q_len > 0;

		uint64_t rng = o->seed ? o->seed : 1, kicks = 0, kept = 0;
		bool timed = stop > 0, limited = o->max_kicks > 0;
		t.logging = true;
		while ((timed || limited) && npits >= 8 && t.r >= 0) {
			if (limited && kicks >= o->max_kicks)
				break;
			if (timed && (kicks & 15) == 0 && now_s() >= stop) {
				rep->cut_by_budget |= limited;
				break;
			}
			kicks++;
			t.n_log = 0;
			double delta = kick(&t, &rng, (uint32_t)(next_random(&rng) % npits));
			if (isnan(delta))
				continue;
			delta -= local_search(&t);
			if (delta < -EPS)
				kept++;
			else
				undo_log(&t);
		}
		r = t.r;
		rep->kicks = kicks;
		rep->kicks_kept = kept;
	}
	if (r >= 0) {
		/* read the path from S, away from D */
		bool forward = succ(&t, t.start) != t.dummy;
		uint32_t v = t.start;
		for (size_t k = 0; k < npits; k++) {
			v = forward ? succ(&t, v) : pred(&t, v);
			perm[k] = pit_of[v];
		}
	}
	tsp_free(&t);
	return r;
}

/* ---------------------------------------------------------------- serpentine */

struct row_key { long row; double x; size_t id; };

static int cmp_row(const void *a, const void *b)
{
	const struct row_key *p = a, *q = b;
	if (p->row != q->row)
		return p->row < q->row ? -1 : 1;
	bool odd = p->row & 1;
	if (p->x != q->x)
		return (p->x < q->x) != odd ? -1 : 1;
	return p->id < q->id ? -1 : p->id > q->id;
}

/* The paper's order: rows of one pit pitch, left to right then right to
 * left. Rows are numbered from whichever plate edge is nearer the start, and
 * the first row runs away from the start's side. */
static int order_serpentine(const double *xy, size_t n, const order_options_t *o, size_t *perm)
{
	double y0 = INFINITY, y1 = -INFINITY, x0 = INFINITY, x1 = -INFINITY;
	for (size_t i = 0; i < n; i++) {
		y0 = MIN(y0, xy[2 * i + 1]), y1 = MAX(y1, xy[2 * i + 1]);
		x0 = MIN(x0, xy[2 * i]), x1 = MAX(x1, xy[2 * i]);
	}
	bool from_top = fabs(o->start[1] - y1) < fabs(o->start[1] - y0);
	bool from_right = fabs(o->start[0] - x1) < fabs(o->start[0] - x0);
	double pitch = o->row_pitch > 0 ? o->row_pitch : 1.0;
	_cleanup_free_ struct row_key *k = malloc((n ? n : 1) * sizeof *k);
	if (!k)
		return -ENOMEM;
	for (size_t i = 0; i < n; i++) {
		double y = from_top ? y1 - xy[2 * i + 1] : xy[2 * i + 1] - y0;
		double x = from_right ? x1 - xy[2 * i] : xy[2 * i] - x0;
		k[i] = (struct row_key){ (long)floor(y / pitch + 0.5), x, i };
	}
	qsort(k, n, sizeof *k, cmp_row);
	for (size_t i = 0; i < n; i++)
		perm[i] = k[i].id;
	return 0;
}

/* ---------------------------------------------------------------- entry points */

int order_points(const double *xy, size_t n, const order_options_t *o, size_t *perm, order_report_t *rep)
{
	order_report_t report = { 0 };
	double t0 = now_s();
	int r = 0;
	if (n > UINT32_MAX - 4)
		return -E2BIG;
	if (o->method == ORDER_TSP && n >= 3)
		r = order_tsp(xy, n, o, o->budget_s > 0 ? t0 + o->budget_s : 0, perm, &report);
	else if (o->method == ORDER_SERPENTINE)
		r = order_serpentine(xy, n, o, perm);
	else
		for (size_t i = 0; i < n; i++)
			perm[i] = i;
	if (r < 0)
		return r;

	report.length_mm = order_path_length(xy, perm, n);
	if (n) {
		double lead[3] = { xy[2 * perm[0]] - o->start[0], xy[2 * perm[0] + 1] - o->start[1], 0 };
		report.lead_in_mm = hypot(lead[0], lead[1]);
		if (o->machine) {
			report.travel_s = estimate_rapid_time(o->machine, lead);
			for (size_t i = 1; i < n; i++) {
				double d[3] = { xy[2 * perm[i]] - xy[2 * perm[i - 1]],
						xy[2 * perm[i] + 1] - xy[2 * perm[i - 1] + 1], 0 };
				report.travel_s += estimate_rapid_time(o->machine, d);
			}
		}
	}
	if (!(o->method == ORDER_TSP && n >= 3) && (r = order_two_nn_bound(xy, n, &report.bound_mm)) < 0)
		return r;
	report.ratio = report.bound_mm > 0 ? report.length_mm / report.bound_mm : 1;
	report.seconds = now_s() - t0;
	if (rep)
		*rep = report;
	return 0;
}

void order_budget_note(const order_report_t *r, const order_options_t *o, char *buf, size_t sz)
{
	if (!r->cut_by_budget) {
		snprintf(buf, sz, "%s", "");
		return;
	}
	char done[96];
	if (o->max_kicks)
		snprintf(done, sizeof done, "after %llu of its %llu kicks", (unsigned long long)r->kicks,
			 (unsigned long long)o->max_kicks);
	else
		snprintf(done, sizeof done, "before its local search ended");
	snprintf(buf, sz, "the --order-budget of %g s stopped the tsp search %s: this order depends on the machine's "
		 "speed; without --order-budget it is the same on every run", o->budget_s, done);
}

/* The plan's metrics get an "order" object with the report, next to the
 * planner's own; metrics that are not a JSON object are left alone. */
static int record_metrics(plan_t *plan, order_method_t method, const order_report_t *r)
{
	json_t *root = plan->metrics_json ? json_loads(plan->metrics_json, 0, NULL) : json_object();
	if (!json_is_object(root)) {
		json_decref(root);
		return 0;
	}
	json_t *o = json_pack("{s:s, s:f, s:f, s:f, s:f, s:f}", "method", order_method_to_string(method), "length_mm",
			      r->length_mm, "lead_in_mm", r->lead_in_mm, "travel_s", r->travel_s, "two_nn_bound_mm",
			      r->bound_mm, "ratio", r->ratio);
	char *text = o && json_object_set_new(root, "order", o) == 0 ? json_dumps(root, JSON_COMPACT) : NULL;
	json_decref(root);
	if (!text)
		return -ENOMEM;
	free(plan->metrics_json);
	plan->metrics_json = text;
	return 0;
}

int order_plan(plan_t *plan, const order_options_t *o, order_report_t *report, char *err, size_t errsz)
{
	size_t n = plan->n_pits;
	_cleanup_free_ double *xy = malloc((n ? n : 1) * 2 * sizeof *xy);
	_cleanup_free_ size_t *perm = malloc((n ? n : 1) * sizeof *perm);
	_cleanup_free_ pit_t *pits = malloc((n ? n : 1) * sizeof *pits);
	if (!xy || !perm || !pits)
		return -ENOMEM;
	for (size_t i = 0; i < n; i++) {
		xy[2 * i] = plan->pits[i].x;
		xy[2 * i + 1] = plan->pits[i].y;
	}
	order_options_t opt = *o;
	if (opt.row_pitch <= 0)
		opt.row_pitch = (plan->diameter + plan->wall) * sqrt(3) / 2;
	order_report_t rep;
	int r = order_points(xy, n, &opt, perm, &rep);
	if (r >= 0 && !(isfinite(rep.travel_s) && isfinite(rep.length_mm)))
		return errmsg(err, errsz, -ERANGE, "ordering %zu pits: the travel time on machine '%s' comes out as %g s, "
			      "not a time; are its max_rate and accel settings real?", n, o->machine ? o->machine->name : "?",
			      rep.travel_s);
	if (r >= 0)
		r = record_metrics(plan, o->method, &rep);
	if (r < 0) {
		if (err && errsz)
			snprintf(err, errsz, "ordering %zu pits failed: %s", n, strerror(-r));
		return r;
	}
	for (size_t i = 0; i < n; i++)
		pits[i] = plan->pits[perm[i]];
	memcpy(plan->pits, pits, n * sizeof *pits);
	snprintf(plan->order, sizeof plan->order, "%s", order_method_to_string(o->method));
	if (report)
		*report = rep;
	return 0;
}
