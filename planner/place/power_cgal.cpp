/*
 * power_cgal.cpp — power cells clipped to a rectangle, from CGAL's
 * Regular_triangulation_2. The one translation unit that includes CGAL
 * (it takes ~30 s and ~700 MB to compile; keep it to this file).
 *
 * CGAL is pitmill's chosen dependency for the power diagram (a project
 * decision, docs/design.md "Decisions"): the diagram's combinatorics come
 * from the regular triangulation, never from hand-written geometry. Speed
 * work goes around it (parallel clipping, fewer builds, warm starts), not
 * in place of it.
 *
 * The power diagram is the dual of the regular (weighted Delaunay)
 * triangulation: site i's cell is the intersection of the half-planes
 *   |x - p_i|^2 - w_i <= |x - p_j|^2 - w_j
 * over its neighbours j in the triangulation. A site the triangulation
 * hides has no vertex and an empty cell. So the work is:
 *   1. insert the weighted points one after another along a Hilbert curve
 *      (CGAL's spatial_sort), each located from the face of the one before,
 *      remembering each point's index as vertex info. The order is kept in
 *      the diagram: a Lloyd loop's next build, of sites that moved a little,
 *      inserts in the same order and skips the sort (~15 % of an
 *      insertion); any order gives the same triangulation, a coherent one
 *      only makes each point's location walk short;
 *   2. for every vertex, start from the rectangle and clip it by the
 *      half-plane of each neighbour (Sutherland–Hodgman), labelling each
 *      polygon edge with the neighbour whose bisector it lies on, or with
 *      "rectangle";
 *   3. areas and centroids by the shoelace formula, in coordinates relative
 *      to the site so that large plates lose no precision;
 *   4. adjacency: the neighbours that left an edge in the clipped cell, with
 *      the edge's length, averaged over the two cells that share it so the
 *      CSR is symmetric (the Newton solver needs a symmetric Laplacian).
 * Step 2 only reads the triangulation, so the vertices are split between
 * threads; so are, by site index, step 4's means and the copy into the
 * output (at 100,000 sites those serial loops took a tenth of a build).
 * Each site's result depends on nothing but its own inputs, so the diagram
 * is the same whatever the thread count.
 *
 * In local coordinates u = x - p_i and d = p_j - p_i the half-plane is
 *   f(u) = 2 u·d - |d|^2 + (w_j - w_i) <= 0.
 *
 * No C++ exception leaves this file: allocation failure is -ENOMEM, a CGAL
 * failure -EIO.
 */
#include "planner/place/power.h"

/* CGAL's own consistency checks cost a third of the build; the predicates
 * stay exact (filtered) without them. */
#define CGAL_NDEBUG 1
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Regular_triangulation_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>
#include <CGAL/Spatial_sort_traits_adapter_2.h>
#include <CGAL/spatial_sort.h>
#include <boost/property_map/property_map.hpp>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <thread>
#include <vector>

namespace {

typedef CGAL::Exact_predicates_inexact_constructions_kernel K;
typedef CGAL::Regular_triangulation_vertex_base_2<K> Vbase;
typedef CGAL::Triangulation_vertex_base_with_info_2<size_t, K, Vbase> Vb;
typedef CGAL::Regular_triangulation_face_base_2<K> Fb;
typedef CGAL::Triangulation_data_structure_2<Vb, Fb> Tds;
typedef CGAL::Regular_triangulation_2<K, Tds> Regular;
typedef K::Point_2 Point;
typedef K::Weighted_point_2 Wpoint;

const size_t RECTANGLE = SIZE_MAX; /* edge label of the clipping rectangle */

struct Vertex {
	double x, y;   /* relative to the site */
	size_t label;  /* what the edge from this vertex to the next lies on */
};

struct Edge {
	size_t nbr;
	double length; /* as this cell measured it */
	double mean;   /* of the two cells' lengths, 0 when the other lacks the edge */
};

/* Where cell i's results live: in the buffers of the thread that built it. */
struct Cell {
	size_t part = 0, poly = 0, n_poly = 0, edge = 0, n_edge = 0, n_kept = 0;
	double area = 0, cx = 0, cy = 0;
};

/* One thread's output, appended cell after cell. */
struct Part {
	std::vector<Vertex> polys;
	std::vector<Edge> edges;
};

struct Input {
	const double *x, *y, *w;
	size_t n;
	double x0, y0, x1, y1;
	const size_t *order; /* insertion order, or NULL: sort along a Hilbert curve */
};

/* Clips `poly` by f(u) = 2 u·d - |d|^2 + dw <= 0; the new edge gets `label`.
 * f is evaluated once per vertex, and a half-plane that holds every vertex
 * costs no copy. */
void clip(std::vector<Vertex> &poly, std::vector<Vertex> &scratch, std::vector<double> &f, double dx, double dy,
	  double dw, size_t label)
{
	const double c = dx * dx + dy * dy - dw;
	const size_t m = poly.size();
	f.resize(m);
	bool cut = false;
	for (size_t k = 0; k < m; k++) {
		f[k] = 2 * (poly[k].x * dx + poly[k].y * dy) - c;
		cut |= f[k] > 0;
	}
	if (!cut)
		return;
	scratch.clear();
	for (size_t k = 0; k < m; k++) {
		const size_t k1 = k + 1 < m ? k + 1 : 0;
		const Vertex &a = poly[k], &b = poly[k1];
		const bool ain = f[k] <= 0, bin = f[k1] <= 0;
		if (ain)
			scratch.push_back(a);
		if (ain != bin) {
			const double t = f[k] / (f[k] - f[k1]);
			scratch.push_back({ a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), ain ? label : a.label });
		}
	}
	poly.swap(scratch);
}

/* Area, centroid and the neighbour edges of a clipped polygon; false when
 * nothing with area is left. */
bool measure(const std::vector<Vertex> &p, Cell &cell, std::vector<Edge> &edges)
{
	const size_t m = p.size();
	double a2 = 0, sx = 0, sy = 0;
	edges.clear();
	for (size_t k = 0; k < m; k++) {
		const Vertex &a = p[k], &b = p[k + 1 < m ? k + 1 : 0];
		const double cross = a.x * b.y - b.x * a.y;
		a2 += cross;
		sx += (a.x + b.x) * cross;
		sy += (a.y + b.y) * cross;
		if (a.label != RECTANGLE) {
			const double ex = b.x - a.x, ey = b.y - a.y, len = std::sqrt(ex * ex + ey * ey);
			if (len > 0)
				edges.push_back({ a.label, len, 0 });
		}
	}
	if (!(a2 > 0) || m < 3) /* clipped away, or degenerate to a segment */
		return false;
	cell.area = a2 / 2;
	cell.cx = sx / (3 * a2);
	cell.cy = sy / (3 * a2);
	/* one entry per neighbour: a bisector meets a convex cell in one edge,
	 * but clipping can split it at a rectangle corner */
	std::sort(edges.begin(), edges.end(), [](const Edge &u, const Edge &v) { return u.nbr < v.nbr; });
	size_t out = 0;
	for (size_t k = 0; k < edges.size(); k++) {
		if (out > 0 && edges[out - 1].nbr == edges[k].nbr)
			edges[out - 1].length += edges[k].length;
		else
			edges[out++] = edges[k];
	}
	edges.resize(out);
	return true;
}

/* The neighbours of vertex v: its triangulation neighbours, or every other
 * vertex while the triangulation is still a point or a line. */
void neighbours_of(const Regular &rt, Regular::Vertex_handle v, const std::vector<Regular::Vertex_handle> &all,
		   std::vector<size_t> &out)
{
	out.clear();
	if (rt.dimension() < 2) {
		for (Regular::Vertex_handle u : all)
			if (u != v)
				out.push_back(u->info());
		return;
	}
	Regular::Vertex_circulator c = rt.incident_vertices(v), done = c;
	do {
		if (!rt.is_infinite(c))
			out.push_back(c->info());
	} while (++c != done);
}

/* Builds the cells of vertices[begin, end) into `part`. */
void build_cells(const Input &in, const Regular &rt, const std::vector<Regular::Vertex_handle> &vertices,
		 size_t begin, size_t end, size_t part_index, Part &part, std::vector<Cell> &cells)
{
	std::vector<size_t> nbrs;
	std::vector<Vertex> poly, scratch;
	std::vector<double> f;
	std::vector<Edge> edges;
	part.polys.reserve((end - begin) * 7);
	part.edges.reserve((end - begin) * 6);
	for (size_t k = begin; k < end; k++) {
		const size_t i = vertices[k]->info();
		neighbours_of(rt, vertices[k], vertices, nbrs);
		const double px = in.x[i], py = in.y[i];
		poly.assign({ { in.x0 - px, in.y0 - py, RECTANGLE }, { in.x1 - px, in.y0 - py, RECTANGLE },
			      { in.x1 - px, in.y1 - py, RECTANGLE }, { in.x0 - px, in.y1 - py, RECTANGLE } });
		for (size_t j : nbrs) {
			if (poly.empty())
				break;
			clip(poly, scratch, f, in.x[j] - px, in.y[j] - py, in.w[j] - in.w[i], j);
		}
		Cell &cell = cells[i];
		if (!measure(poly, cell, edges))
			continue;
		cell.part = part_index;
		cell.poly = part.polys.size();
		cell.n_poly = poly.size();
		cell.edge = part.edges.size();
		cell.n_edge = edges.size();
		part.polys.insert(part.polys.end(), poly.begin(), poly.end());
		part.edges.insert(part.edges.end(), edges.begin(), edges.end());
	}
}

/* Runs work(t) for t in [0, threads): part 0 in the caller, the others in
 * threads (in the caller, too, when a thread cannot start). False when a
 * part threw (bad_alloc), reported once all have finished. */
template <class Work> bool run_parts(unsigned threads, Work work)
{
	bool failed = false;
	auto guarded = [&](unsigned t) {
		try {
			work(t);
		} catch (...) {
			__atomic_store_n(&failed, true, __ATOMIC_RELAXED);
		}
	};
	std::vector<std::thread> pool;
	unsigned started = 1;
	for (; started < threads; started++) {
		try {
			pool.emplace_back(guarded, started);
		} catch (...) {
			break; /* no more threads: the caller does the rest */
		}
	}
	guarded(0);
	for (unsigned t = started; t < threads; t++)
		guarded(t);
	for (std::thread &t : pool)
		t.join();
	return !failed;
}

int build(const Input &in, power_diagram_t *out)
{
	out->order = (size_t *)malloc(std::max<size_t>(in.n, 1) * sizeof(size_t));
	if (!out->order)
		return -ENOMEM;
	if (in.order) {
		std::copy(in.order, in.order + in.n, out->order);
	} else {
		std::vector<Point> points;
		points.reserve(in.n);
		for (size_t i = 0; i < in.n; i++) {
			points.emplace_back(in.x[i], in.y[i]);
			out->order[i] = i;
		}
		typedef boost::iterator_property_map<std::vector<Point>::const_iterator,
						     boost::typed_identity_property_map<size_t>, Point, const Point &>
			Index_to_point;
		CGAL::spatial_sort(out->order, out->order + in.n,
				   CGAL::Spatial_sort_traits_adapter_2<K, Index_to_point>(Index_to_point(points.cbegin())));
	}
	Regular rt;
	Regular::Face_handle hint;
	for (size_t k = 0; k < in.n; k++) {
		const size_t i = out->order[k];
		Regular::Vertex_handle v = rt.insert(Wpoint(Point(in.x[i], in.y[i]), in.w[i]), hint);
		if (v != Regular::Vertex_handle()) { /* Vertex_handle(): hidden on arrival */
			v->info() = i;
			hint = v->face();
		}
	}
	std::vector<Regular::Vertex_handle> vertices;
	vertices.reserve(rt.number_of_vertices());
	for (Regular::Finite_vertices_iterator v = rt.finite_vertices_begin(); v != rt.finite_vertices_end(); ++v)
		vertices.push_back(v);

	std::vector<Cell> cells(in.n);
	unsigned threads = std::max(1u, std::min(8u, std::thread::hardware_concurrency()));
	if (vertices.size() < 4096)
		threads = 1;
	std::vector<Part> parts(threads);
	const size_t chunk = (vertices.size() + threads - 1) / threads;
	if (!run_parts(threads, [&](unsigned t) {
		    build_cells(in, rt, vertices, std::min(vertices.size(), t * chunk),
				std::min(vertices.size(), (t + 1) * chunk), t, parts[t], cells);
	    }))
		return -ENOMEM;

	/* symmetric adjacency: keep an edge only if both cells have it, with
	 * the mean of the two lengths (a + b and b + a round alike, so both
	 * cells get the same value); each cell reads the lengths, writes only
	 * its own means, so the cells are split between threads by index */
	auto edges_of = [&](size_t i) { return parts[cells[i].part].edges.data() + cells[i].edge; };
	auto length_of = [&](size_t j, size_t i) {
		const Edge *e = edges_of(j), *end = e + cells[j].n_edge;
		const Edge *it = std::lower_bound(e, end, i, [](const Edge &u, size_t v) { return u.nbr < v; });
		return it != end && it->nbr == i ? it->length : 0.0;
	};
	const size_t index_chunk = (in.n + threads - 1) / threads;
	auto index_range = [&](unsigned t, auto &&fn) {
		for (size_t i = std::min(in.n, t * index_chunk); i < std::min(in.n, (t + 1) * index_chunk); i++)
			fn(i);
	};
	run_parts(threads, [&](unsigned t) {
		index_range(t, [&](size_t i) {
			Edge *e = edges_of(i);
			for (size_t k = 0; k < cells[i].n_edge; k++) {
				const double other = length_of(e[k].nbr, i);
				e[k].mean = other > 0 ? (e[k].length + other) / 2 : 0;
				cells[i].n_kept += e[k].mean > 0;
			}
		});
	});

	out->n_sites = in.n;
	out->cell_start = (size_t *)malloc((in.n + 1) * sizeof(size_t));
	out->nbr_start = (size_t *)malloc((in.n + 1) * sizeof(size_t));
	if (!out->cell_start || !out->nbr_start)
		return -ENOMEM;
	out->cell_start[0] = out->nbr_start[0] = 0;
	out->n_hidden = 0;
	for (size_t i = 0; i < in.n; i++) {
		out->cell_start[i + 1] = out->cell_start[i] + cells[i].n_poly;
		out->nbr_start[i + 1] = out->nbr_start[i] + cells[i].n_kept;
		out->n_hidden += cells[i].n_poly == 0;
	}
	const size_t n_vertices = out->cell_start[in.n], n_edges = out->nbr_start[in.n];
	out->vx = (double *)malloc(std::max<size_t>(n_vertices, 1) * sizeof(double));
	out->vy = (double *)malloc(std::max<size_t>(n_vertices, 1) * sizeof(double));
	out->area = (double *)malloc(std::max<size_t>(in.n, 1) * sizeof(double));
	out->cx = (double *)malloc(std::max<size_t>(in.n, 1) * sizeof(double));
	out->cy = (double *)malloc(std::max<size_t>(in.n, 1) * sizeof(double));
	out->nbr = (size_t *)malloc(std::max<size_t>(n_edges, 1) * sizeof(size_t));
	out->nbr_edge = (double *)malloc(std::max<size_t>(n_edges, 1) * sizeof(double));
	if (!out->vx || !out->vy || !out->area || !out->cx || !out->cy || !out->nbr || !out->nbr_edge)
		return -ENOMEM;
	run_parts(threads, [&](unsigned t) {
		index_range(t, [&](size_t i) {
			const Cell &c = cells[i];
			const Vertex *poly = parts[c.part].polys.data() + c.poly;
			for (size_t k = 0, v = out->cell_start[i]; k < c.n_poly; k++, v++) {
				out->vx[v] = in.x[i] + poly[k].x;
				out->vy[v] = in.y[i] + poly[k].y;
			}
			const Edge *edge = edges_of(i);
			for (size_t k = 0, e = out->nbr_start[i]; k < c.n_edge; k++)
				if (edge[k].mean > 0) {
					out->nbr[e] = edge[k].nbr;
					out->nbr_edge[e++] = edge[k].mean;
				}
			out->area[i] = c.area;
			out->cx[i] = in.x[i] + c.cx;
			out->cy[i] = in.y[i] + c.cy;
		});
	});
	return 0;
}

/* The order must be a permutation, or a site would be missed or inserted
 * twice. */
static bool is_permutation(const size_t *order, size_t n)
{
	std::vector<bool> seen(n, false);
	for (size_t k = 0; k < n; k++) {
		if (order[k] >= n || seen[order[k]])
			return false;
		seen[order[k]] = true;
	}
	return true;
}

} // namespace

extern "C" int power_diagram_build_in_order(const double *x, const double *y, const double *w, size_t n, double x0,
					    double y0, double x1, double y1, const size_t *order, power_diagram_t *out)
{
	memset(out, 0, sizeof *out);
	if (!(x0 < x1) || !(y0 < y1) || !std::isfinite(x0) || !std::isfinite(x1) || !std::isfinite(y0) ||
	    !std::isfinite(y1))
		return -EINVAL;
	for (size_t i = 0; i < n; i++)
		if (!std::isfinite(x[i]) || !std::isfinite(y[i]) || !std::isfinite(w[i]))
			return -EINVAL;
	int r;
	try {
		if (order && !is_permutation(order, n))
			return -EINVAL;
		r = build(Input{ x, y, w, n, x0, y0, x1, y1, order }, out);
	} catch (const std::bad_alloc &) {
		r = -ENOMEM;
	} catch (...) {
		r = -EIO;
	}
	if (r < 0)
		power_diagram_free(out);
	return r;
}

extern "C" int power_diagram_build(const double *x, const double *y, const double *w, size_t n, double x0,
				   double y0, double x1, double y1, power_diagram_t *out)
{
	return power_diagram_build_in_order(x, y, w, n, x0, y0, x1, y1, NULL, out);
}

extern "C" void power_diagram_free(power_diagram_t *pd)
{
	free(pd->cell_start);
	free(pd->vx);
	free(pd->vy);
	free(pd->area);
	free(pd->cx);
	free(pd->cy);
	free(pd->nbr_start);
	free(pd->nbr);
	free(pd->nbr_edge);
	free(pd->order);
	memset(pd, 0, sizeof *pd);
}
