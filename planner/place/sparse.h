/*
 * sparse.h — a sparse symmetric positive definite solve: the C face of
 * planner/sparse_eigen.cpp (Eigen's SimplicialLDLT with an AMD ordering).
 *
 * The placement's Newton step solves the power diagram's Laplacian; that
 * matrix is sparse (about seven entries a row), symmetric and, once one
 * weight is pinned or the diagonal is nudged, positive definite. A direct
 * factorisation beat conjugate gradient four-fold at 100,000 cells.
 */
#ifndef PITMILL_PLANNER_SPARSE_H
#define PITMILL_PLANNER_SPARSE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Solves A x = b. A is n x n in CSR form (row i holds col/val[row_start[i]
 * .. row_start[i+1]), both triangles, any order, duplicates added).
 * Returns 0, -EINVAL (bad index, n too large), -EDOM (not positive
 * definite) or -ENOMEM. */
int sparse_spd_solve(size_t n, const size_t *row_start, const size_t *col, const double *val, const double *b,
		     double *x);

#ifdef __cplusplus
}
#endif

#endif
