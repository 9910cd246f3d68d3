/*
 * order.h — the drilling order: a short open path through every pit,
 * starting where the machine is.
 *
 * Between two pits the machine only travels, so the order decides how much
 * of a job is travel. `tsp` builds a path along a Hilbert curve, improves it
 * with Lin–Kernighan steps (chains of up to four 2-opt moves) and Or-opt
 * moves over k-nearest-neighbour candidate lists with don't-look bits, then runs an iterated local search (local double-bridge
 * kicks, kept only when the path gets shorter) for a number of kicks. The
 * work, not the clock, ends the search by default, so the same plan and
 * options give the same order on every machine. A time budget is a cap
 * laid over that work: it bounds the whole ordering, construction and
 * report included, and the report says when it cut the work short (the
 * order then depends on the machine's speed). The cost of a hop is its travel time on the machine
 * (per-axis rate and acceleration: a 1.3 mm hop is acceleration-bound) or,
 * optionally, its length. `serpentine` is the paper's row-by-row order;
 * `none` keeps the order the pits came in.
 *
 * Quality is reported against the 2-NN lower bound: every pit of a path is
 * joined to two others, at best its two nearest neighbours, so half the sum
 * of those two distances over all pits bounds any closed tour from below.
 * It is loose on spacing-limited sets (the Held–Karp bound, in bench/order,
 * is ~3 % above it on blue noise).
 */
#ifndef PITMILL_PLANNER_ORDER_H
#define PITMILL_PLANNER_ORDER_H

#include "planner/machine.h"
#include "planner/plan.h"

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum order_method { ORDER_NONE, ORDER_SERPENTINE, ORDER_TSP } order_method_t;
typedef enum order_cost { ORDER_COST_TIME, ORDER_COST_DISTANCE } order_cost_t;

int order_method_from_string(const char *s, order_method_t *ret);
const char *order_method_to_string(order_method_t m);
int order_cost_from_string(const char *s, order_cost_t *ret);
const char *order_cost_to_string(order_cost_t c);

typedef struct order_options {
	order_method_t method;
	order_cost_t cost;          /* time needs a machine; without one, distance */
	const machine_t *machine;   /* NULL: distance cost */
	double start[2];            /* where the path starts, plate mm */
	double budget_s;            /* wall-clock cap on the whole of order_points() (0, the default: none) */
	uint64_t max_kicks;         /* the search's work (default ORDER_DEFAULT_KICKS); 0: no kicks without a
				     * budget, kicks until the budget with one */
	uint64_t seed;
	double row_pitch;           /* serpentine row height, mm; 0: from the plan's pit spacing */
} order_options_t;

#define ORDER_DEFAULT_KICKS 50000

/* tsp, time cost, ORDER_DEFAULT_KICKS kicks, no time budget, seed 1: reproducible. */
void order_options_init(order_options_t *o);
/* Start where the machine starts, and time hops on it. */
void order_options_for_machine(order_options_t *o, const machine_t *m);

typedef struct order_report {
	double length_mm;    /* pit-to-pit path length */
	double lead_in_mm;   /* start position to the first pit */
	double travel_s;     /* rapid time of the path incl. lead-in, rest to rest per hop (machine given) */
	double bound_mm;     /* 2-NN lower bound */
	double ratio;        /* length_mm / bound_mm */
	uint64_t kicks, kicks_kept;
	double seconds;      /* wall-clock time spent */
	bool cut_by_budget;  /* the time budget ended the search before its local search or kicks were done */
} order_report_t;

/* Orders n points (xy[2i], xy[2i+1]): perm[k] is the k-th point to visit. */
int order_points(const double *xy, size_t n, const order_options_t *o, size_t *perm, order_report_t *report);
/* Reorders the plan's pits in place, records the method in plan->order and
 * the report as "order" in plan->metrics_json. */
int order_plan(plan_t *plan, const order_options_t *o, order_report_t *report, char *err, size_t errsz);

/* When the time budget cut the search short, a sentence saying so and what
 * gives a reproducible order; else "". */
void order_budget_note(const order_report_t *r, const order_options_t *o, char *buf, size_t sz);

/* Length of the path through perm (without a lead-in). */
double order_path_length(const double *xy, const size_t *perm, size_t n);
/* The 2-NN lower bound of n points. */
int order_two_nn_bound(const double *xy, size_t n, double *ret);

#endif
