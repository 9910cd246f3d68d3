/*
 * test_order.c — the drilling order: a permutation in every method, the
 * provable optimum on a hexagonal grid, kicks that never lengthen the path,
 * reproducibility from a seed, and the distance to the 2-NN bound on 10,000
 * blue-noise pits. Searches are limited by kick counts, not time, so the
 * results do not depend on the machine's speed.
 */
#include "common/macro.h"
#include "planner/machine.h"
#include "planner/order/order.h"
#include "tests/harness.h"
#include "tests/held_karp.h"
#include "tests/synth.h"

#include <stdlib.h>

static double *points_of(const plan_t *plan)
{
	double *xy = malloc(2 * plan->n_pits * sizeof *xy);
	for (size_t i = 0; xy && i < plan->n_pits; i++)
		xy[2 * i] = plan->pits[i].x, xy[2 * i + 1] = plan->pits[i].y;
	return xy;
}

static order_options_t counted(order_method_t method, uint64_t kicks)
{
	order_options_t o;
	order_options_init(&o);
	o.method = method;
	o.cost = ORDER_COST_DISTANCE;
	o.budget_s = 0;
	o.max_kicks = kicks;
	o.start[0] = 200, o.start[1] = 200;
	return o;
}

static bool is_permutation(const size_t *perm, size_t n)
{
	_cleanup_free_ bool *seen = calloc(n, sizeof *seen);
	for (size_t i = 0; i < n; i++) {
		if (perm[i] >= n || seen[perm[i]])
			return false;
		seen[perm[i]] = true;
	}
	return true;
}

TEST(order_every_method_is_a_permutation)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 40, 40, 11) == 0);
	_cleanup_free_ double *xy = points_of(&plan);
	_cleanup_free_ size_t *perm = malloc(plan.n_pits * sizeof *perm);
	for (int m = ORDER_NONE; m <= ORDER_TSP; m++) {
		order_options_t o = counted((order_method_t)m, 500);
		o.row_pitch = 0.9;
		order_report_t rep;
		ASSERT_OK(order_points(xy, plan.n_pits, &o, perm, &rep));
		EXPECT_MSG(is_permutation(perm, plan.n_pits), "%s is not a permutation", order_method_to_string(o.method));
		EXPECT_NEAR(rep.length_mm, order_path_length(xy, perm, plan.n_pits), 1e-9);
	}
	/* tiny inputs */
	for (size_t n = 0; n < 9; n++) {
		order_options_t o = counted(ORDER_TSP, 50);
		ASSERT_OK(order_points(xy, n, &o, perm, NULL));
		EXPECT_MSG(is_permutation(perm, n), "n = %zu", n);
	}
}

TEST(order_hex_grid_reaches_the_serpentine_optimum)
{
	/* every hop is at least one pitch, so n-1 pitches is optimal, and the
	 * serpentine achieves it on a hexagonal grid */
	_cleanup_plan_ plan_t plan;
	const double pitch = 1.3;
	ASSERT(synth_hex(&plan, 30, 24, pitch, 5) == 0);
	size_t n = plan.n_pits;
	_cleanup_free_ double *xy = points_of(&plan);
	_cleanup_free_ size_t *perm = malloc(n * sizeof *perm);
	order_options_t o = counted(ORDER_SERPENTINE, 0);
	o.row_pitch = pitch * sqrt(3) / 2;
	order_report_t serp, tsp;
	ASSERT_OK(order_points(xy, n, &o, perm, &serp));
	EXPECT_NEAR(serp.length_mm, (double)(n - 1) * pitch, 1e-6);
	o = counted(ORDER_TSP, 20000);
	ASSERT_OK(order_points(xy, n, &o, perm, &tsp));
	EXPECT(is_permutation(perm, n));
	EXPECT_NEAR(tsp.length_mm, serp.length_mm, 1e-6);
	EXPECT_NEAR(tsp.bound_mm, (double)n * pitch, 1e-6);
	/* the Held–Karp bound is tight here: a spanning tree of pitch-long hops */
	double hk;
	ASSERT_OK(held_karp_bound(xy, n, tsp.length_mm, &hk));
	EXPECT_NEAR(hk, (double)(n - 1) * pitch, 1e-6);
}

/* The shortest open path through n <= 16 points by dynamic programming over
 * subsets: best[S][j], the shortest path through the set S ending at j. With
 * `start`, every path begins with the hop from there (the order's lead-in). */
static double shortest_open_path(const double *xy, size_t n, const double *start)
{
	size_t full = (size_t)1 << n;
	_cleanup_free_ double *best = malloc(full * n * sizeof *best);
	for (size_t s = 0; s < full * n; s++)
		best[s] = INFINITY;
	for (size_t j = 0; j < n; j++)
		best[((size_t)1 << j) * n + j] = start ? hypot(xy[2 * j] - start[0], xy[2 * j + 1] - start[1]) : 0;
	for (size_t s = 1; s < full; s++)
		for (size_t j = 0; j < n; j++) {
			double here = best[s * n + j];
			if (!(s >> j & 1) || here == INFINITY)
				continue;
			for (size_t k = 0; k < n; k++)
				if (!(s >> k & 1)) {
					size_t t = (s | (size_t)1 << k) * n + k;
					best[t] = MIN(best[t], here + hk_dist(xy, j, k));
				}
		}
	double shortest = INFINITY;
	for (size_t j = 0; j < n; j++)
		shortest = MIN(shortest, best[(full - 1) * n + j]);
	return shortest;
}

/* n points uniform in a 20 mm square: sets small enough to solve exactly. */
static void random_small_set(double *xy, size_t n, uint64_t *rng)
{
	for (size_t i = 0; i < 2 * n; i++)
		xy[i] = 20 * synth_uniform(rng);
}

TEST(order_small_sets_reach_the_exact_optimum)
{
	/* every gain the search books must be real: on sets small enough to
	 * solve exactly, the kicked search ends on the optimum from the start */
	uint64_t rng = 21;
	for (int set = 0; set < 8; set++) {
		const size_t n = 13;
		double xy[2 * 13];
		random_small_set(xy, n, &rng);
		order_options_t o = counted(ORDER_TSP, 3000);
		o.start[0] = 10, o.start[1] = -5;
		double optimum = shortest_open_path(xy, n, o.start);
		size_t perm[13];
		order_report_t rep;
		ASSERT_OK(order_points(xy, n, &o, perm, &rep));
		EXPECT(is_permutation(perm, n));
		EXPECT_MSG(fabs(rep.lead_in_mm + rep.length_mm - optimum) < 1e-9, "set %d: lead-in + path %.9f, optimum %.9f",
			   set, rep.lead_in_mm + rep.length_mm, optimum);
	}
}

TEST(order_held_karp_bound_is_below_the_exact_optimum)
{
	uint64_t rng = 9;
	for (int set = 0; set < 6; set++) {
		const size_t n = 12;
		double xy[2 * 12];
		random_small_set(xy, n, &rng);
		double optimum = shortest_open_path(xy, n, NULL), hk;
		size_t perm[12];
		order_options_t o = counted(ORDER_TSP, 2000);
		order_report_t rep;
		ASSERT_OK(order_points(xy, n, &o, perm, &rep));
		ASSERT_OK(held_karp_bound(xy, n, rep.length_mm, &hk));
		EXPECT_MSG(hk <= optimum + 1e-9, "set %d: Held-Karp %.9f above the optimum %.9f", set, hk, optimum);
		EXPECT_MSG(hk >= 0.98 * optimum, "set %d: Held-Karp %.6f, optimum %.6f: the ascent did not tighten it", set, hk,
			   optimum);
		EXPECT_MSG(rep.length_mm >= optimum - 1e-9, "set %d: a path shorter than the optimum", set);
	}
}

TEST(order_kicks_never_lengthen_and_seed_reproduces)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 50, 50, 3) == 0);
	size_t n = plan.n_pits;
	_cleanup_free_ double *xy = points_of(&plan);
	_cleanup_free_ size_t *perm = malloc(n * sizeof *perm), *again = malloc(n * sizeof *again);
	machine_t m;
	machine_init_grbl_default(&m);
	static const uint64_t kicks[] = { 0, 10, 100, 1000, 5000 };
	for (int cost = 0; cost < 2; cost++) {
		double prev = INFINITY;
		for (size_t i = 0; i < ARRAY_SIZE(kicks); i++) {
			order_options_t o = counted(ORDER_TSP, kicks[i]);
			if (cost) {
				o.cost = ORDER_COST_TIME;
				o.machine = &m;
			}
			order_report_t rep;
			ASSERT_OK(order_points(xy, n, &o, perm, &rep));
			double value = cost ? rep.travel_s : rep.length_mm;
			EXPECT_MSG(value <= prev + 1e-9, "cost %d: %llu kicks gave %.9f after %.9f", cost,
				   (unsigned long long)kicks[i], value, prev);
			prev = value;
		}
	}
	order_options_t o = counted(ORDER_TSP, 2000);
	o.seed = 42;
	ASSERT_OK(order_points(xy, n, &o, perm, NULL));
	ASSERT_OK(order_points(xy, n, &o, again, NULL));
	EXPECT(memcmp(perm, again, n * sizeof *perm) == 0);
}

TEST(order_blue_noise_10k_within_6_percent_of_2nn)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 130, 130, 1) == 0);
	size_t n = plan.n_pits;
	EXPECT(n >= 9000);
	_cleanup_free_ double *xy = points_of(&plan);
	_cleanup_free_ size_t *perm = malloc(n * sizeof *perm);
	order_options_t o = counted(ORDER_TSP, 20000);
	order_report_t rep;
	ASSERT_OK(order_points(xy, n, &o, perm, &rep));
	EXPECT(is_permutation(perm, n));
	EXPECT_LE(rep.ratio, 1.06);
	EXPECT_NEAR(rep.ratio, rep.length_mm / rep.bound_mm, 1e-12);
	/* the start is honoured: the path begins near (200, 200) rather than anywhere */
	EXPECT_LE(rep.lead_in_mm, hypot(200 - 129, 200 - 129) + 5);
}

TEST(order_plan_reorders_pits_and_keeps_them_manufacturable)
{
	_cleanup_plan_ plan_t plan, before;
	ASSERT(synth_blue_noise(&plan, 30, 30, 9) == 0);
	plan_init(&before);
	ASSERT_OK(plan_copy(&before, &plan));
	order_options_t o = counted(ORDER_TSP, 300);
	char err[256];
	order_report_t rep;
	ASSERT_OK(order_plan(&plan, &o, &rep, err, sizeof err));
	EXPECT_STR_EQ(plan.order, "tsp");
	EXPECT(plan.metrics_json && strstr(plan.metrics_json, "\"order\"") && strstr(plan.metrics_json, "two_nn_bound_mm"));
	EXPECT_INT_EQ(plan.n_pits, before.n_pits);
	EXPECT_OK(plan_check_manufacturable(&plan, err, sizeof err));
	/* same multiset of pits: every pit of the old plan is in the new one with its depth */
	double sum_before = 0, sum_after = 0;
	for (size_t i = 0; i < plan.n_pits; i++) {
		sum_before += before.pits[i].x * 3 + before.pits[i].y * 7 + before.pits[i].depth * 11;
		sum_after += plan.pits[i].x * 3 + plan.pits[i].y * 7 + plan.pits[i].depth * 11;
	}
	EXPECT_NEAR(sum_after, sum_before, 1e-6);
	order_method_t m;
	EXPECT(order_method_from_string("zigzag", &m) == -EINVAL);
}

TEST(order_budget_bounds_construction_and_search_alike)
{
	/* a budget spent before the search begins: the construction still runs
	 * and gives a path, the local search stops where it is and no kick
	 * starts, so the path is longer than the finished local search's */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 60, 60, 4) == 0);
	size_t n = plan.n_pits;
	_cleanup_free_ double *xy = points_of(&plan);
	_cleanup_free_ size_t *perm = malloc(n * sizeof *perm);
	order_options_t o = counted(ORDER_TSP, 0);
	order_report_t finished, cut;
	ASSERT_OK(order_points(xy, n, &o, perm, &finished));
	o.budget_s = 1e-9;
	o.max_kicks = 1000;
	ASSERT_OK(order_points(xy, n, &o, perm, &cut));
	EXPECT(is_permutation(perm, n));
	EXPECT_INT_EQ(cut.kicks, 0);
	EXPECT_MSG(cut.length_mm > finished.length_mm, "cut short %.3f mm, finished %.3f mm", cut.length_mm,
		   finished.length_mm);
	EXPECT_NEAR(cut.bound_mm, finished.bound_mm, 1e-9);
}

TEST(order_default_is_work_bound_and_reproducible)
{
	/* the defaults: a number of kicks, no clock, so two runs agree and the
	 * report says nothing was cut */
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 40, 40, 7) == 0);
	size_t n = plan.n_pits;
	_cleanup_free_ double *xy = points_of(&plan);
	_cleanup_free_ size_t *a = malloc(n * sizeof *a), *b = malloc(n * sizeof *b);
	order_options_t o;
	order_options_init(&o);
	o.cost = ORDER_COST_DISTANCE;
	EXPECT_NEAR(o.budget_s, 0, 0);
	EXPECT_INT_EQ(o.max_kicks, ORDER_DEFAULT_KICKS);
	order_report_t ra, rb;
	ASSERT_OK(order_points(xy, n, &o, a, &ra));
	ASSERT_OK(order_points(xy, n, &o, b, &rb));
	EXPECT_INT_EQ(ra.kicks, ORDER_DEFAULT_KICKS);
	EXPECT(!ra.cut_by_budget);
	EXPECT(!memcmp(a, b, n * sizeof *a));
}

TEST(order_budget_cut_is_reported)
{
	_cleanup_plan_ plan_t plan;
	ASSERT(synth_blue_noise(&plan, 60, 60, 4) == 0);
	size_t n = plan.n_pits;
	_cleanup_free_ double *xy = points_of(&plan);
	_cleanup_free_ size_t *perm = malloc(n * sizeof *perm);
	order_options_t o = counted(ORDER_TSP, 1000000);
	o.budget_s = 1e-9;
	order_report_t r;
	ASSERT_OK(order_points(xy, n, &o, perm, &r));
	EXPECT(r.cut_by_budget);
	char note[256];
	order_budget_note(&r, &o, note, sizeof note);
	EXPECT_MSG(strstr(note, "stopped the tsp search after 0 of its 1000000 kicks"), "%s", note);
	/* a budget with no kick count is the search's intended end, not a cut */
	o.max_kicks = 0;
	o.budget_s = 0.05;
	ASSERT_OK(order_points(xy, n, &o, perm, &r));
	order_budget_note(&r, &o, note, sizeof note);
	EXPECT_MSG(!r.cut_by_budget || strstr(note, "before its local search ended"), "%s", note);
}
