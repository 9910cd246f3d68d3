/*
 * sparse_eigen.cpp — see sparse.h. Eigen stays in this translation unit so
 * that no C file, and not the CGAL one, pays for its templates.
 *
 * SimplicialLDLT reads the lower triangle only; the matrix arrives with both
 * triangles (the natural form of a graph Laplacian in CSR), so the upper
 * entries are skipped while the triplets are gathered. No C++ exception
 * leaves this file.
 */
#include "planner/place/sparse.h"

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include <cerrno>
#include <climits>
#include <new>
#include <vector>

namespace {

int solve(size_t n, const size_t *row_start, const size_t *col, const double *val, const double *b, double *x)
{
	if (n > (size_t)INT_MAX)
		return -EINVAL;
	std::vector<Eigen::Triplet<double, int>> lower;
	lower.reserve(row_start[n] / 2 + n);
	for (size_t i = 0; i < n; i++)
		for (size_t k = row_start[i]; k < row_start[i + 1]; k++) {
			if (col[k] >= n)
				return -EINVAL;
			if (col[k] >= i)
				lower.emplace_back((int)col[k], (int)i, val[k]);
		}
	Eigen::SparseMatrix<double, Eigen::ColMajor, int> a((int)n, (int)n);
	a.setFromTriplets(lower.begin(), lower.end());
	Eigen::SimplicialLDLT<Eigen::SparseMatrix<double, Eigen::ColMajor, int>, Eigen::Lower> ldlt(a);
	if (ldlt.info() != Eigen::Success)
		return -EDOM;
	Eigen::Map<const Eigen::VectorXd> rhs(b, (Eigen::Index)n);
	Eigen::Map<Eigen::VectorXd> sol(x, (Eigen::Index)n);
	sol = ldlt.solve(rhs);
	if (ldlt.info() != Eigen::Success || !sol.allFinite())
		return -EDOM;
	return 0;
}

} // namespace

extern "C" int sparse_spd_solve(size_t n, const size_t *row_start, const size_t *col, const double *val,
				const double *b, double *x)
{
	try {
		return solve(n, row_start, col, val, b, x);
	} catch (const std::bad_alloc &) {
		return -ENOMEM;
	} catch (...) {
		return -EIO;
	}
}
