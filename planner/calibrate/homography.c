/*
 * homography.c — direct linear transform with normalisation (homography.h).
 *
 * For a pair (x, y) -> (u, v) and H with h33 = 1, the projective equations
 *   u (h7 x + h8 y + 1) = h1 x + h2 y + h3
 *   v (h7 x + h8 y + 1) = h4 x + h5 y + h6
 * are linear in h1..h8. Both point sets are first normalised (T, T'), the
 * eight unknowns solved for the normalised pairs, and the result
 * denormalised: H = T'^-1 Hn T.
 */
#include "planner/calibrate/homography.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

/* Similarity moving the points' centroid to the origin and their mean
 * distance from it to sqrt 2. */
static int normaliser(const double (*p)[2], size_t n, double T[9])
{
	double cx = 0, cy = 0, d = 0;
	for (size_t i = 0; i < n; i++) {
		cx += p[i][0];
		cy += p[i][1];
	}
	cx /= (double)n;
	cy /= (double)n;
	for (size_t i = 0; i < n; i++)
		d += hypot(p[i][0] - cx, p[i][1] - cy);
	d /= (double)n;
	if (!(d > 0) || !isfinite(d))
		return -EDOM;
	double s = M_SQRT2 / d;
	double t[9] = { s, 0, -s * cx, 0, s, -s * cy, 0, 0, 1 };
	memcpy(T, t, sizeof t);
	return 0;
}

static void mat3_mul(const double a[9], const double b[9], double out[9])
{
	double r[9];
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			r[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
	memcpy(out, r, sizeof r);
}

static int mat3_inverse(const double m[9], double out[9])
{
	double c[9] = {
		m[4] * m[8] - m[5] * m[7], m[2] * m[7] - m[1] * m[8], m[1] * m[5] - m[2] * m[4],
		m[5] * m[6] - m[3] * m[8], m[0] * m[8] - m[2] * m[6], m[2] * m[3] - m[0] * m[5],
		m[3] * m[7] - m[4] * m[6], m[1] * m[6] - m[0] * m[7], m[0] * m[4] - m[1] * m[3],
	};
	double det = m[0] * c[0] + m[1] * c[3] + m[2] * c[6];
	double scale = 0;
	for (int i = 0; i < 9; i++)
		scale = MAX(scale, fabs(m[i]));
	if (!(fabs(det) > 1e-12 * scale * scale * scale))
		return -EDOM;
	for (int i = 0; i < 9; i++)
		out[i] = c[i] / det;
	return 0;
}

/* Solves the n x n system A x = b in place (Gaussian elimination with
 * partial pivoting); -EDOM when a pivot is negligible against the matrix. */
static int solve_linear(double *A, double *b, size_t n)
{
	double scale = 0;
	for (size_t i = 0; i < n * n; i++)
		scale = MAX(scale, fabs(A[i]));
	for (size_t k = 0; k < n; k++) {
		size_t p = k;
		for (size_t i = k + 1; i < n; i++)
			if (fabs(A[i * n + k]) > fabs(A[p * n + k]))
				p = i;
		if (!(fabs(A[p * n + k]) > 1e-10 * scale))
			return -EDOM;
		if (p != k) {
			for (size_t j = 0; j < n; j++) {
				double t = A[k * n + j];
				A[k * n + j] = A[p * n + j];
				A[p * n + j] = t;
			}
			double t = b[k];
			b[k] = b[p];
			b[p] = t;
		}
		for (size_t i = k + 1; i < n; i++) {
			double f = A[i * n + k] / A[k * n + k];
			for (size_t j = k; j < n; j++)
				A[i * n + j] -= f * A[k * n + j];
			b[i] -= f * b[k];
		}
	}
	for (size_t k = n; k-- > 0;) {
		double s = b[k];
		for (size_t j = k + 1; j < n; j++)
			s -= A[k * n + j] * b[j];
		b[k] = s / A[k * n + k];
	}
	return 0;
}

int homography_fit(const double (*from)[2], const double (*to)[2], size_t n, homography_t *ret)
{
	if (n < 4)
		return -EINVAL;
	double T[9], Tp[9], Tp_inv[9];
	int r;
	if ((r = normaliser(from, n, T)) < 0 || (r = normaliser(to, n, Tp)) < 0 || (r = mat3_inverse(Tp, Tp_inv)) < 0)
		return r;

	/* normal equations N h = c of the 2n x 8 system */
	double N[64] = { 0 }, c[8] = { 0 };
	for (size_t i = 0; i < n; i++) {
		double x = T[0] * from[i][0] + T[2], y = T[4] * from[i][1] + T[5];
		double u = Tp[0] * to[i][0] + Tp[2], v = Tp[4] * to[i][1] + Tp[5];
		double rows[2][9] = {
			{ x, y, 1, 0, 0, 0, -u * x, -u * y, u },
			{ 0, 0, 0, x, y, 1, -v * x, -v * y, v },
		};
		for (int k = 0; k < 2; k++)
			for (int a = 0; a < 8; a++) {
				for (int b = 0; b < 8; b++)
					N[8 * a + b] += rows[k][a] * rows[k][b];
				c[a] += rows[k][a] * rows[k][8];
			}
	}
	if ((r = solve_linear(N, c, 8)) < 0)
		return r;
	double Hn[9] = { c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], 1 };
	for (int i = 0; i < 8; i++)
		if (!isfinite(c[i]))
			return -EDOM;
	mat3_mul(Tp_inv, Hn, ret->h);
	mat3_mul(ret->h, T, ret->h);
	/* a homography that folds the plane (det ~ 0) is as good as none */
	double dummy[9];
	if (mat3_inverse(ret->h, dummy) < 0)
		return -EDOM;
	return 0;
}

int homography_apply(const homography_t *H, double x, double y, double *u, double *v)
{
	const double *h = H->h;
	double w = h[6] * x + h[7] * y + h[8];
	if (!(fabs(w) > 1e-12 * (fabs(h[6] * x) + fabs(h[7] * y) + fabs(h[8]))))
		return -EDOM;
	*u = (h[0] * x + h[1] * y + h[2]) / w;
	*v = (h[3] * x + h[4] * y + h[5]) / w;
	return 0;
}

int homography_invert(const homography_t *H, homography_t *ret)
{
	return mat3_inverse(H->h, ret->h);
}
