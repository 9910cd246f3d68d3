/*
 * synth.h — synthetic plans for the toolpath tests and benchmarks: a
 * hexagonal grid, blue noise (Bridson's Poisson-disc sampling, the spacing a
 * placement guarantees and little more) and a "ccpd-like" set (a hexagonal
 * grid jittered the way a capacity-constrained relaxation leaves it). All are
 * deterministic in their seed and satisfy plan_check_manufacturable().
 */
#ifndef PITMILL_TESTS_SYNTH_H
#define PITMILL_TESTS_SYNTH_H

#include "planner/output/heightmap.h"
#include "planner/plan.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static inline uint64_t synth_random(uint64_t *s)
{
	uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
	z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
	z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
	return z ^ (z >> 31);
}

static inline double synth_uniform(uint64_t *s)
{
	return (double)(synth_random(s) >> 11) * 0x1.0p-53;
}

/* A plate in wood-like material: 0.8 mm pits, 0.2 mm wall, depths up to 2 mm. */
static inline void synth_plate(plan_t *plan, double width, double height)
{
	static const double depth[] = { 0, 1, 2 }, albedo[] = { 0.6, 0.4, 0.3 };
	plan_init(plan);
	plan->width = width;
	plan->height = height;
	plan->margin = 1;
	plan->diameter = 0.8;
	plan->wall = 0.2;
	strcpy(plan->material, "wood");
	plan->cell_area = 1;
	plan->max_depth = 2;
	plan->plunge_feed = 150;
	plan->spindle_rpm = 8000;
	plan_set_table(plan, depth, albedo, 3);
}

static inline int synth_add(plan_t *plan, size_t *cap, double x, double y, double depth)
{
	if (plan->n_pits == *cap) {
		size_t c = *cap ? 2 * *cap : 1024;
		pit_t *p = realloc(plan->pits, c * sizeof *p);
		if (!p)
			return -1;
		plan->pits = p;
		*cap = c;
	}
	plan->pits[plan->n_pits++] = (pit_t){ .x = x, .y = y, .depth = depth, .albedo = 0.4, .area = 1 };
	return 0;
}

static inline double synth_depth(uint64_t *rng, double max)
{
	return 0.05 + synth_uniform(rng) * (max - 0.05);
}

/* Rows of pits `pitch` apart, odd rows shifted by half a pitch. */
static inline int synth_hex(plan_t *plan, double width, double height, double pitch, uint64_t seed)
{
	synth_plate(plan, width, height);
	size_t cap = 0;
	double lo = plan->margin + plan->diameter / 2;
	double dy = pitch * sqrt(3) / 2;
	for (int j = 0; lo + j * dy <= height - lo; j++)
		for (int i = 0;; i++) {
			double x = lo + (j & 1 ? pitch / 2 : 0) + i * pitch;
			if (x > width - lo)
				break;
			if (synth_add(plan, &cap, x, lo + j * dy, synth_depth(&seed, plan->max_depth)) < 0)
				return -1;
		}
	return 0;
}

/* Bridson's Poisson-disc sampling at spacing diameter + wall. */
static inline int synth_blue_noise(plan_t *plan, double width, double height, uint64_t seed)
{
	synth_plate(plan, width, height);
	double r = plan->diameter + plan->wall + 1e-9, lo = plan->margin + plan->diameter / 2;
	double w = width - 2 * lo, h = height - 2 * lo, cell = r / sqrt(2);
	size_t nx = (size_t)(w / cell) + 1, ny = (size_t)(h / cell) + 1, cap = 0;
	int32_t *grid = malloc(nx * ny * sizeof *grid);
	size_t *active = malloc(nx * ny * sizeof *active), n_active = 0;
	if (!grid || !active) {
		free(grid);
		free(active);
		return -1;
	}
	memset(grid, 0xff, nx * ny * sizeof *grid);
	double x = w * synth_uniform(&seed), y = h * synth_uniform(&seed);
	int ret = synth_add(plan, &cap, lo + x, lo + y, synth_depth(&seed, plan->max_depth));
	grid[(size_t)(y / cell) * nx + (size_t)(x / cell)] = 0;
	active[n_active++] = 0;
	while (n_active && ret == 0) {
		size_t k = synth_random(&seed) % n_active, from = active[k];
		double fx = plan->pits[from].x - lo, fy = plan->pits[from].y - lo;
		int tries;
		for (tries = 0; tries < 30; tries++) {
			double a = 2 * M_PI * synth_uniform(&seed), d = r * (1 + synth_uniform(&seed));
			double px = fx + d * cos(a), py = fy + d * sin(a);
			if (px < 0 || py < 0 || px > w || py > h)
				continue;
			long cx = (long)(px / cell), cy = (long)(py / cell);
			int ok = 1;
			for (long j = cy - 2; j <= cy + 2 && ok; j++)
				for (long i = cx - 2; i <= cx + 2 && ok; i++) {
					if (i < 0 || j < 0 || i >= (long)nx || j >= (long)ny)
						continue;
					int32_t q = grid[(size_t)j * nx + (size_t)i];
					if (q >= 0 && hypot(plan->pits[q].x - lo - px, plan->pits[q].y - lo - py) < r)
						ok = 0;
				}
			if (!ok)
				continue;
			grid[(size_t)cy * nx + (size_t)cx] = (int32_t)plan->n_pits;
			active[n_active++] = plan->n_pits;
			ret = synth_add(plan, &cap, lo + px, lo + py, synth_depth(&seed, plan->max_depth));
			break;
		}
		if (tries == 30)
			active[k] = active[--n_active];
	}
	free(grid);
	free(active);
	return ret;
}

/* A hexagonal grid at the pitch that puts 10,000 pits on 130 x 130 mm (1.39 mm),
 * each pit moved by up to 0.15 mm. */
static inline int synth_ccpd_like(plan_t *plan, double width, double height, uint64_t seed)
{
	if (synth_hex(plan, width, height, 1.39, seed) < 0)
		return -1;
	double lo = plan->margin + plan->diameter / 2;
	for (size_t i = 0; i < plan->n_pits; i++) {
		double a = 2 * M_PI * synth_uniform(&seed), d = 0.15 * synth_uniform(&seed);
		plan->pits[i].x = fmin(fmax(plan->pits[i].x + d * cos(a), lo), width - lo);
		plan->pits[i].y = fmin(fmax(plan->pits[i].y + d * sin(a), lo), height - lo);
	}
	return 0;
}

/* A board as it comes off the saw: bowed by `bow` mm along X (highest in
 * the middle), twisted by `twist` mm corner to corner, shifted by `offset`,
 * written into the nodes of `h`. */
static inline void synth_warped_board(heightmap_t *h, double bow, double twist, double offset)
{
	for (size_t j = 0; j < h->ny; j++)
		for (size_t i = 0; i < h->nx; i++) {
			double u = (double)i / (double)(h->nx - 1) * 2 - 1, v = (double)j / (double)(h->ny - 1) * 2 - 1;
			h->z[j * h->nx + i] = bow * (1 - u * u) + twist * u * v + offset;
		}
}

#endif
