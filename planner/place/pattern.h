/*
 * pattern.h — how regular a pit layout looks: hexagonal bond order and the
 * radially averaged power spectrum of the positions.
 *
 * The paper (§5.1) rejects layouts whose regularity the eye picks up: a
 * lattice inside flat regions with a disordered band elsewhere. These are
 * the two measures pitmill holds its placements to (bench/placement prints
 * them, tests/unit/test_placement.c asserts them, docs/design.md explains
 * them):
 *
 *   ψ6  the bond order of pit i is ψ6_i = mean over its Delaunay
 *       neighbours j of e^{6iθ_ij}, θ_ij the angle of p_j - p_i. Over the
 *       pits at least `inset` inside the box, "local" is the mean of
 *       |ψ6_i| (1 for a perfect hexagonal neighbourhood, ≈ 0.4 for dart
 *       throwing) and "global" is |mean ψ6_i| (1 when one lattice
 *       orientation spans the plate, ≈ 0 for grains of many orientations
 *       or no lattice at all).
 *
 *   spectrum  the periodogram P(f) = |Σ t_j e^{-2πi f·p_j}|² / Σ t_j² of
 *       the positions under a separable Hann taper t (so the plate's edges
 *       do not leak into every frequency), on a square grid of
 *       frequencies, averaged over rings. Frequencies are in units of 1/h,
 *       h the hexagonal spacing of the same count in the same box: a hex
 *       lattice has its first Bragg peaks at |f| = 2/√3 ≈ 1.155. White
 *       noise is 1 everywhere; blue noise is below 1 at low frequencies,
 *       rises to a soft ring near 1 and settles at 1. `peak` is the largest
 *       single P(f) at |f| >= 0.5, in units of that white-noise level: a
 *       lattice's Bragg peak is of the order of the pit count, noise's
 *       largest sample a few tens at most.
 */
#ifndef PITMILL_PLANNER_PATTERN_H
#define PITMILL_PLANNER_PATTERN_H

#include <stddef.h>

typedef struct pattern_order {
	double local, global;  /* mean |ψ6_i|, |mean ψ6_i| */
	size_t counted;        /* pits far enough inside the box */
	/* mean distance to the nearest neighbour, of the pits inside and of
	 * those in the band within `inset` of the edge: a band that looks
	 * like the interior has the same */
	double nn_interior, nn_border;
} pattern_order_t;

/* ψ6 over the pits at least `inset` inside [x0, x1] x [y0, y1], with
 * neighbours from the Delaunay triangulation of all n pits, and the
 * nearest-neighbour means. Returns 0, -EINVAL (no pit that far inside) or
 * -ENOMEM / -EIO. */
int pattern_bond_order(const double *x, const double *y, size_t n, double x0, double y0, double x1, double y1,
		       double inset, pattern_order_t *out);

#define PATTERN_SPECTRUM_MAX_BINS 256

typedef struct pattern_spectrum {
	size_t bins;
	double bin_width;                         /* in 1/h */
	double power[PATTERN_SPECTRUM_MAX_BINS];  /* ring mean of P; ring k is [k, k+1) bin widths */
	double peak, peak_f;                      /* the largest P at |f| >= 0.5 and its |f| */
} pattern_spectrum_t;

/* The spectrum of the n points in the box, rings of `bin_width` up to
 * bins x bin_width (both in 1/h), the frequency grid as fine as a ring.
 * Costs about n x (2 bins)^2 / 2 complex multiply-adds. Returns 0 or
 * -EINVAL (fewer than two points, an empty box, bins not in 1 ..
 * PATTERN_SPECTRUM_MAX_BINS). */
int pattern_spectrum(const double *x, const double *y, size_t n, double x0, double y0, double x1, double y1,
		     size_t bins, double bin_width, pattern_spectrum_t *out);

#endif
