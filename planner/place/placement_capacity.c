/*
 * placement_capacity.c — equal cell areas by Newton's method on the power
 * weights.
 *
 * The physics: the bisector of sites i and j under the power distance
 * |x - p|^2 - w is the line 2 x·(p_j - p_i) = |p_j|^2 - |p_i|^2 - w_j + w_i.
 * Raising w_i by dw slides it towards j by dw / (2 d_ij), d_ij = |p_i - p_j|,
 * so cell i gains l_ij dw / (2 d_ij) of area across an edge of length l_ij
 * and cell j loses as much. Hence
 *   dA_i/dw_j = -l_ij / (2 d_ij)   (j a neighbour),
 *   dA_i/dw_i = sum_j l_ij / (2 d_ij),
 * the graph Laplacian of the diagram: symmetric, positive semi-definite,
 * with the constant vector as its null space (adding a constant to every
 * weight changes nothing). The rectangle's sides do not move with w.
 *
 * Newton solves J delta = target - A. Pinning one weight (adding a spring to
 * its diagonal) removes the null space; since the residual sums to zero the
 * pin costs nothing: the spring's force 1·J delta = 0 makes delta_0 = 0.
 * Far from the solution a full step can empty a cell, where the Jacobian
 * loses rank, so the step is damped as in Kitagawa, Mérigot and Thibert
 * (2019): halve it until every cell keeps at least half of the smallest
 * starting area and the residual norm falls by a factor (1 - t/2). Inside a
 * Lloyd step the full step is also kept when it lowers the residual at
 * all: measured at 10k pits, λ = 4, a full step short of the factor was
 * followed by halved steps that lowered the residual less, at a diagram
 * build each (50 builds for 40 steps; with the rule, 43). For the same
 * reason a Lloyd step halves at most twice and otherwise leaves the
 * weights for the next step: from the irregular start at λ = 4 (in units
 * of mean E) the deeper line searches took 53 builds for 10 steps, the
 * cut one 35, for the same δ_X and mean E at the pits to 0.03 of its
 * λ = 0 value.
 *
 * Inside a Lloyd step the sites move right after, so the step's systems
 * are solved only to a 5 % residual, by Jacobi-preconditioned conjugate
 * gradient: the residual left by one centroid move is local (high
 * frequency), which CG removes in a few dozen iterations, where a sparse
 * factorisation of a 100,000-cell Laplacian costs ~0.5 s. The final solve
 * at fixed sites uses the factorisation (planner/sparse.h) to 1e-10.
 *
 * The paper's rule w += ±dA^2 moves one weight at a time by an amount with
 * no relation to the cell's neighbours; measured on 2,000 pits it is still
 * 12 % off after 2,000 iterations. Newton reaches 1e-10 in about five.
 */
#include "planner/place/placement_internal.h"
#include "planner/place/sparse.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

double capacity_error(const power_diagram_t *pd, double domain_area)
{
	const double n = (double)pd->n_sites;
	double worst = 0;
	for (size_t i = 0; i < pd->n_sites; i++)
		worst = MAX(worst, fabs(pd->area[i] * n / domain_area - 1));
	return worst;
}

int capacity_jacobian(const power_diagram_t *pd, const double *x, const double *y, size_t **ret_start,
		      size_t **ret_col, double **ret_val)
{
	const size_t n = pd->n_sites, nnz = n + pd->nbr_start[n];
	_cleanup_free_ size_t *start = malloc((n + 1) * sizeof *start);
	_cleanup_free_ size_t *col = malloc(MAX(nnz, (size_t)1) * sizeof *col);
	_cleanup_free_ double *val = malloc(MAX(nnz, (size_t)1) * sizeof *val);
	if (!start || !col || !val)
		return -ENOMEM;
	size_t k = 0;
	for (size_t i = 0; i < n; i++) {
		start[i] = k;
		const size_t diag = k++;
		col[diag] = i;
		val[diag] = 0;
		for (size_t e = pd->nbr_start[i]; e < pd->nbr_start[i + 1]; e++) {
			const size_t j = pd->nbr[e];
			const double dx = x[i] - x[j], dy = y[i] - y[j], d = sqrt(dx * dx + dy * dy);
			const double g = d > 0 ? pd->nbr_edge[e] / (2 * d) : 0;
			col[k] = j;
			val[k++] = -g;
			val[diag] += g;
		}
	}
	start[n] = k;
	*ret_start = TAKE_PTR(start);
	*ret_col = TAKE_PTR(col);
	*ret_val = TAKE_PTR(val);
	return 0;
}

/* Jacobi-preconditioned conjugate gradient from delta = 0, until the
 * residual is `rel_tol` of the right-hand side's. Returns 0, or -EAGAIN
 * when max_iter steps did not get there. */
static int pcg_solve(size_t n, const size_t *start, const size_t *col, const double *val, const double *rhs,
		     double rel_tol, unsigned max_iter, double *delta)
{
	_cleanup_free_ double *res = malloc(n * sizeof *res), *z = malloc(n * sizeof *z);
	_cleanup_free_ double *dir = malloc(n * sizeof *dir), *adir = malloc(n * sizeof *adir);
	if (!res || !z || !dir || !adir)
		return -ENOMEM;
	double rz = 0, rhs2 = 0;
	for (size_t i = 0; i < n; i++) {
		delta[i] = 0;
		res[i] = rhs[i];
		z[i] = dir[i] = res[i] / val[start[i]];
		rz += res[i] * z[i];
		rhs2 += rhs[i] * rhs[i];
	}
	const double goal = rel_tol * rel_tol * rhs2;
	double r2 = rhs2; /* |res|^2, summed in the update pass */
	for (unsigned it = 0; it < max_iter; it++) {
		if (r2 <= goal)
			return 0;
		double pap = 0;
		for (size_t i = 0; i < n; i++) {
			double s = 0;
			for (size_t k = start[i]; k < start[i + 1]; k++)
				s += val[k] * dir[col[k]];
			adir[i] = s;
			pap += dir[i] * s;
		}
		const double alpha = rz / pap;
		double rz_next = 0;
		r2 = 0;
		for (size_t i = 0; i < n; i++) {
			delta[i] += alpha * dir[i];
			res[i] -= alpha * adir[i];
			z[i] = res[i] / val[start[i]];
			rz_next += res[i] * z[i];
			r2 += res[i] * res[i];
		}
		const double beta = rz_next / rz;
		rz = rz_next;
		for (size_t i = 0; i < n; i++)
			dir[i] = z[i] + beta * dir[i];
	}
	return -EAGAIN;
}

int capacity_newton_direction(const power_diagram_t *pd, const double *x, const double *y, double domain_area,
			      double inexact, double *delta)
{
	const size_t n = pd->n_sites;
	if (n == 0)
		return 0;
	_cleanup_free_ size_t *start = NULL, *col = NULL;
	_cleanup_free_ double *val = NULL;
	int r = capacity_jacobian(pd, x, y, &start, &col, &val);
	if (r < 0)
		return r;
	_cleanup_free_ double *rhs = malloc(n * sizeof *rhs);
	if (!rhs)
		return -ENOMEM;
	const double target = domain_area / (double)n;
	double mean_diag = 0;
	for (size_t i = 0; i < n; i++) {
		rhs[i] = target - pd->area[i];
		mean_diag += val[start[i]] / (double)n;
	}
	if (!(mean_diag > 0)) /* a single cell, or no edges: nothing to exchange */
		return memset(delta, 0, n * sizeof *delta), 0;
	/* the pin, plus a nudge far below the entries' scale so that a cell
	 * that lost every edge still leaves the matrix definite */
	val[start[0]] += mean_diag;
	for (size_t i = 0; i < n; i++)
		val[start[i]] += 1e-12 * mean_diag;
	if (inexact > 0 && pcg_solve(n, start, col, val, rhs, inexact, 300, delta) == 0)
		return 0;
	return sparse_spd_solve(n, start, col, val, rhs, delta);
}

static double residual_norm(const power_diagram_t *pd, double target)
{
	double s = 0;
	for (size_t i = 0; i < pd->n_sites; i++)
		s += (pd->area[i] - target) * (pd->area[i] - target);
	return sqrt(s);
}

static double min_area(const power_diagram_t *pd)
{
	double m = INFINITY;
	for (size_t i = 0; i < pd->n_sites; i++)
		m = MIN(m, pd->area[i]);
	return m;
}

int capacity_solve(const double *x, const double *y, double *w, size_t n, const place_domain_t *d, double tol,
		   double inexact, unsigned max_iter, power_diagram_t *pd, unsigned *ret_steps)
{
	const double area = place_domain_area(d), target = area / (double)n;
	const double floor_area = 0.5 * MIN(min_area(pd), target);
	_cleanup_free_ double *delta = malloc(n * sizeof *delta), *trial = malloc(n * sizeof *trial);
	if (!delta || !trial)
		return -ENOMEM;
	unsigned steps = 0;
	for (; steps < max_iter && capacity_error(pd, area) > tol; steps++) {
		int r = capacity_newton_direction(pd, x, y, area, inexact, delta);
		if (r < 0)
			return r;
		const double norm = residual_norm(pd, target);
		bool accepted = false;
		for (double t = 1; t >= (inexact > 0 ? 0.25 : 1.0 / 1024) && !accepted; t /= 2) {
			for (size_t i = 0; i < n; i++)
				trial[i] = w[i] + t * delta[i];
			_cleanup_power_diagram_ power_diagram_t next = { 0 };
			r = place_build(x, y, trial, n, d, pd, &next);
			if (r < 0)
				return r;
			/* in a Lloyd step, a full step that lowers the residual at all */
			const double decrease = inexact > 0 && t == 1 ? 1 : 1 - t / 2;
			if (min_area(&next) >= floor_area && residual_norm(&next, target) <= decrease * norm) {
				memcpy(w, trial, n * sizeof *w);
				power_diagram_free(pd);
				*pd = next;
				memset(&next, 0, sizeof next);
				accepted = true;
			}
		}
		if (!accepted) /* rounding noise: the residual cannot fall further */
			break;
	}
	if (ret_steps)
		*ret_steps = steps;
	return 0;
}

int place_build_nonempty(const double *x, const double *y, double *w, size_t n, const place_domain_t *d,
			 const power_diagram_t *near, power_diagram_t *out)
{
	int r = place_build(x, y, w, n, d, near, out);
	if (r < 0 || min_area(out) > 0)
		return r;
	power_diagram_free(out);
	memset(w, 0, n * sizeof *w);
	return place_build(x, y, w, n, d, near, out);
}
