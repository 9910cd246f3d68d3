/*
 * bench/order.c — how good and how fast the drilling order is.
 *
 * For blue-noise and ccpd-like pit sets of 10k and 100k pits (and 1M with
 * --1m), orders the pits with the TSP search under the budget the goals
 * allow (1 s, 10 s, 60 s) and prints the wall-clock time of the whole
 * order_points() call (measured here, around it: construction, search and
 * report), the path length, its ratio to the 2-NN lower bound and the
 * process's peak memory.
 * Goals (BENCHMARKS.md): 10k <= 1 s at <= 1.03x; 100k <= 10 s at <= 1.04x;
 * 1M <= 60 s and <= 2 GB.
 *
 * --held-karp also prints, for the 10k sets, the Held–Karp lower bound on
 * the shortest path (tests/held_karp.h: ~20 s each) and the path's ratio to
 * it, which says how far from the optimum the order is; --budget S replaces
 * each size's budget, to see where a longer search goes.
 *
 *   build/bench/order [--1m] [--only 10k|100k|1m] [--held-karp] [--budget S]
 */
#include "planner/order/order.h"
#include "tests/held_karp.h"
#include "tests/synth.h"

#include <stdio.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

struct size { const char *name; size_t pits; double budget; };

static bool with_held_karp;
static double budget_override;

static void print_held_karp(const double *xy, size_t n, const order_report_t *rep)
{
	double hk;
	if (held_karp_bound(xy, n, rep->length_mm, &hk) < 0) {
		fprintf(stderr, "Held-Karp bound: out of memory\n");
		exit(1);
	}
	printf("%-10s %8s       Held-Karp bound %10.1f mm = %.4f x 2-NN; path / Held-Karp %.4f\n", "", "", hk,
	       hk / rep->bound_mm, rep->length_mm / hk);
}

static void run(const char *kind, const struct size *sz)
{
	plan_t plan;
	/* 10,000 blue-noise pits fill about 128 x 128 mm at 1 mm spacing */
	double side = 130 * sqrt((double)sz->pits / 10000.0);
	int r = !strcmp(kind, "blue-noise") ? synth_blue_noise(&plan, side, side, 7)
					    : synth_ccpd_like(&plan, side, side, 7);
	if (r < 0) {
		fprintf(stderr, "out of memory\n");
		exit(1);
	}
	size_t n = plan.n_pits;
	double *xy = malloc(2 * n * sizeof *xy);
	size_t *perm = malloc(n * sizeof *perm);
	for (size_t i = 0; i < n; i++)
		xy[2 * i] = plan.pits[i].x, xy[2 * i + 1] = plan.pits[i].y;
	order_options_t o;
	order_options_init(&o);
	o.cost = ORDER_COST_DISTANCE;
	o.budget_s = budget_override > 0 ? budget_override : sz->budget;
	order_report_t rep;
	double t0 = now_s();
	if (order_points(xy, n, &o, perm, &rep) < 0) {
		fprintf(stderr, "order failed\n");
		exit(1);
	}
	double seconds = now_s() - t0;
	struct rusage ru;
	getrusage(RUSAGE_SELF, &ru);
	printf("%-10s %8zu pits  budget %4.3g s  time %7.3f s  length %10.1f mm  2-NN %10.1f mm  ratio %.4f  "
	       "kicks %9llu  max RSS %5.0f MB\n",
	       kind, n, o.budget_s, seconds, rep.length_mm, rep.bound_mm, rep.ratio,
	       (unsigned long long)rep.kicks, ru.ru_maxrss / 1024.0);
	if (with_held_karp && n <= 20000)
		print_held_karp(xy, n, &rep);
	fflush(stdout);
	free(xy);
	free(perm);
	plan_free(&plan);
}

int main(int argc, char **argv)
{
	static const struct size sizes[] = { { "10k", 10000, 1 }, { "100k", 100000, 10 }, { "1m", 1000000, 60 } };
	int with_1m = 0;
	const char *only = NULL;
	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--1m"))
			with_1m = 1;
		else if (!strcmp(argv[i], "--only") && i + 1 < argc)
			only = argv[++i];
		else if (!strcmp(argv[i], "--held-karp"))
			with_held_karp = true;
		else if (!strcmp(argv[i], "--budget") && i + 1 < argc && (budget_override = atof(argv[++i])) > 0)
			continue;
		else {
			fprintf(stderr, "usage: %s [--1m] [--only 10k|100k|1m] [--held-karp] [--budget S]\n", argv[0]);
			return 2;
		}
	}
	for (size_t s = 0; s < 3; s++) {
		if (only ? strcmp(only, sizes[s].name) : (s == 2 && !with_1m))
			continue;
		run("blue-noise", &sizes[s]);
		run("ccpd-like", &sizes[s]);
	}
	return 0;
}
