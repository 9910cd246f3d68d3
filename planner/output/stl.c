/*
 * stl.c — the plate as a closed triangle mesh (see stl.h).
 *
 * The hard part is the top face: a rectangle with thousands of polygonal
 * holes. It is triangulated as the Delaunay triangulation of the plate's
 * four corners and every hole polygon's corners, built incrementally
 * (walk to the triangle holding the new point, split it, flip edges until
 * every triangle's circumcircle is empty). Coordinates are whole micrometres
 * and the orientation and in-circle tests are evaluated exactly in 64- and
 * 128-bit integers, so the triangulation is exact and the same corner is the
 * same float everywhere in the file. A hole polygon's edge is a chord of the
 * pit circle whose smallest circle stays within the wall, so it is Delaunay
 * and appears in the triangulation; that is verified, not assumed: the
 * triangles made only of one hole's corners must tile that hole exactly
 * (integer areas), or the build fails. Those triangles are dropped and the
 * rest is the top face; walls, pit floors, the plate's sides and its bottom
 * close the solid.
 */
#include "planner/output/stl.h"
#include "planner/errmsg.h"
#include "common/fileio.h"
#include "common/macro.h"

#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#define UM_PER_MM 1000.0
#define NO_TRI UINT32_MAX

typedef struct { int64_t x, y; } ipoint;

/* > 0 when a, b, c turn counter-clockwise; exact. */
static int64_t orient(ipoint a, ipoint b, ipoint c)
{
	return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
}

/* > 0 when d lies inside the circle through the counter-clockwise a, b, c;
 * exact: coordinates below 2^31 keep every product within 128 bits. */
static bool in_circle(ipoint a, ipoint b, ipoint c, ipoint d)
{
	__int128 adx = a.x - d.x, ady = a.y - d.y, bdx = b.x - d.x, bdy = b.y - d.y, cdx = c.x - d.x, cdy = c.y - d.y;
	__int128 al = adx * adx + ady * ady, bl = bdx * bdx + bdy * bdy, cl = cdx * cdx + cdy * cdy;
	__int128 det = al * (bdx * cdy - cdx * bdy) + bl * (cdx * ady - adx * cdy) + cl * (adx * bdy - bdx * ady);
	return det > 0;
}

/* Triangle t: corners v[0..2] counter-clockwise, nb[i] the triangle across the
 * edge opposite v[i] (NO_TRI on the plate's edge). */
struct tri { uint32_t v[3], nb[3]; };

struct dt {
	const ipoint *p;
	struct tri *t;
	size_t n, cap;
	uint32_t *stack;
	size_t n_stack, cap_stack;
	uint32_t last;
	uint64_t rng;
	int r;
};

static int dt_new(struct dt *d, uint32_t a, uint32_t b, uint32_t c, uint32_t na, uint32_t nb_, uint32_t nc,
		  uint32_t *ret)
{
	if (d->n == d->cap) {
		size_t cap = d->cap ? 2 * d->cap : 1024;
		struct tri *p = realloc(d->t, cap * sizeof *p);
		if (!p)
			return -ENOMEM;
		d->t = p, d->cap = cap;
	}
	d->t[d->n] = (struct tri){ { a, b, c }, { na, nb_, nc } };
	*ret = (uint32_t)d->n++;
	return 0;
}

/* In triangle u, replace the neighbour `from` by `to`. */
static void relink(struct dt *d, uint32_t u, uint32_t from, uint32_t to)
{
	if (u == NO_TRI)
		return;
	for (int i = 0; i < 3; i++)
		if (d->t[u].nb[i] == from)
			d->t[u].nb[i] = to;
}

static void push_edge(struct dt *d, uint32_t t)
{
	if (d->n_stack == d->cap_stack) {
		size_t cap = d->cap_stack ? 2 * d->cap_stack : 256;
		uint32_t *p = realloc(d->stack, cap * sizeof *p);
		if (!p) {
			d->r = -ENOMEM;
			return;
		}
		d->stack = p, d->cap_stack = cap;
	}
	d->stack[d->n_stack++] = t;
}

/* Walks from the last triangle towards p (edges tried from a random one, so
 * the walk cannot cycle). Returns the triangle holding p and in *edge the
 * index of the edge p lies on, or -1 if strictly inside. */
static int locate(struct dt *d, ipoint p, uint32_t *ret, int *edge)
{
	uint32_t t = d->last;
	for (size_t steps = 0; steps <= 4 * d->n + 16; steps++) {
		const struct tri *tr = &d->t[t];
		int start = (int)((d->rng = d->rng * 6364136223846793005ull + 1442695040888963407ull) >> 62) % 3;
		int zero = -1, zeros = 0;
		bool moved = false;
		for (int k = 0; k < 3 && !moved; k++) {
			int i = (start + k) % 3;
			int64_t o = orient(d->p[tr->v[(i + 1) % 3]], d->p[tr->v[(i + 2) % 3]], p);
			if (o < 0) {
				if (tr->nb[i] == NO_TRI)
					return -EDOM; /* outside the plate */
				t = tr->nb[i];
				moved = true;
			} else if (o == 0)
				zero = i, zeros++;
		}
		if (moved)
			continue;
		if (zeros > 1)
			return -EEXIST; /* on a corner: a duplicate point */
		*ret = t;
		*edge = zero;
		return 0;
	}
	return -ELOOP;
}

/* Lawson's flips: each stacked triangle has the new point as v[0]; if the
 * triangle across its far edge has a corner inside its circumcircle, flip. */
static void legalize(struct dt *d)
{
	while (d->n_stack) {
		uint32_t t = d->stack[--d->n_stack];
		uint32_t u = d->t[t].nb[0];
		if (u == NO_TRI)
			continue;
		uint32_t p = d->t[t].v[0], a = d->t[t].v[1], b = d->t[t].v[2];
		int j = 0;
		while (d->t[u].nb[j] != t)
			j++;
		uint32_t q = d->t[u].v[j];
		if (!in_circle(d->p[p], d->p[a], d->p[b], d->p[q]))
			continue;
		/* t = (p a b), u = (q b a) -> t = (p a q), u = (p q b) */
		uint32_t t_pa = d->t[t].nb[2], t_bp = d->t[t].nb[1];
		uint32_t u_aq = d->t[u].nb[(j + 1) % 3], u_qb = d->t[u].nb[(j + 2) % 3];
		d->t[t] = (struct tri){ { p, a, q }, { u_aq, u, t_pa } };
		d->t[u] = (struct tri){ { p, q, b }, { u_qb, t_bp, t } };
		relink(d, u_aq, u, t);
		relink(d, t_bp, t, u);
		push_edge(d, t);
		push_edge(d, u);
	}
}

static int insert_point(struct dt *d, uint32_t pi)
{
	uint32_t t;
	int e, r = locate(d, d->p[pi], &t, &e);
	if (r < 0)
		return r;
	struct tri old = d->t[t];
	if (e < 0) {
		/* inside: (a b c) -> (p a b) (p b c) (p c a), reusing t for the first */
		uint32_t a = old.v[0], b = old.v[1], c = old.v[2], t1, t2;
		if ((r = dt_new(d, pi, b, c, old.nb[0], NO_TRI, t, &t1)) < 0 ||
		    (r = dt_new(d, pi, c, a, old.nb[1], t, t1, &t2)) < 0)
			return r;
		d->t[t1].nb[1] = t2;
		d->t[t] = (struct tri){ { pi, a, b }, { old.nb[2], t1, t2 } };
		relink(d, old.nb[0], t, t1);
		relink(d, old.nb[1], t, t2);
		push_edge(d, t), push_edge(d, t1), push_edge(d, t2);
		d->last = t;
	} else {
		/* on the edge opposite v[e] = c, between a and b */
		uint32_t c = old.v[e], a = old.v[(e + 1) % 3], b = old.v[(e + 2) % 3];
		uint32_t u = old.nb[e], t1;
		/* t: (c a b) -> t (p c a) and t1 (p b c) */
		if ((r = dt_new(d, pi, b, c, old.nb[(e + 1) % 3], t, NO_TRI, &t1)) < 0)
			return r;
		d->t[t] = (struct tri){ { pi, c, a }, { old.nb[(e + 2) % 3], NO_TRI, t1 } };
		relink(d, d->t[t1].nb[0], t, t1);
		push_edge(d, t), push_edge(d, t1);
		if (u != NO_TRI) {
			struct tri uo = d->t[u];
			int j = 0;
			while (uo.nb[j] != t)
				j++;
			uint32_t q = uo.v[j], u1; /* u = (q b a) */
			if ((r = dt_new(d, pi, q, b, uo.nb[(j + 2) % 3], t1, u, &u1)) < 0)
				return r;
			d->t[u] = (struct tri){ { pi, a, q }, { uo.nb[(j + 1) % 3], u1, t } };
			relink(d, d->t[u1].nb[0], u, u1);
			d->t[t].nb[1] = u;
			d->t[t1].nb[2] = u1;
			push_edge(d, u), push_edge(d, u1);
		}
		d->last = t;
	}
	legalize(d);
	return d->r;
}

/* ---------------------------------------------------------------- the solid */

struct mesh_builder {
	stl_mesh_t *m;
	size_t cap;
	int r;
};

static void add_tri(struct mesh_builder *b, const float a[3], const float c1[3], const float c2[3])
{
	if (b->r < 0)
		return;
	if (b->m->n_tri == b->cap) {
		size_t cap = b->cap ? 2 * b->cap : 4096;
		float (*p)[3][3] = realloc(b->m->tri, cap * sizeof *p);
		if (!p) {
			b->r = -ENOMEM;
			return;
		}
		b->m->tri = p, b->cap = cap;
	}
	memcpy(b->m->tri[b->m->n_tri][0], a, 3 * sizeof(float));
	memcpy(b->m->tri[b->m->n_tri][1], c1, 3 * sizeof(float));
	memcpy(b->m->tri[b->m->n_tri][2], c2, 3 * sizeof(float));
	b->m->n_tri++;
}

static void vertex(float out[3], ipoint p, double z)
{
	out[0] = (float)(p.x / UM_PER_MM);
	out[1] = (float)(p.y / UM_PER_MM);
	out[2] = (float)z;
}

struct hole { uint32_t first; double depth; };

/* Rounding a pit polygon's corners to the micrometre grid moves each by at
 * most 0.5 µm per axis, which moves a corner's distance from the chord of its
 * two neighbours by at most 0.5·√2·(1 + ½ + ½) = √2 µm. That distance is
 * r·(1 − cos(2π/K)) for a regular K-gon of radius r; while it exceeds √2 µm
 * every corner stays convex, and a convex polygon's edges stay edges of the
 * triangulation. More sides than that and a corner may fold in, and the
 * polygon no longer tiles its opening. The largest such K (0 if not even a
 * triangle fits). */
static int usable_segments(double diameter_mm)
{
	const double r = diameter_mm / 2 * UM_PER_MM;
	int k = 0;
	for (int n = 3; n <= STL_MAX_SEGMENTS && r * (1 - cos(2 * M_PI / n)) > M_SQRT2; n++)
		k = n;
	return k;
}

int stl_build(const plan_t *plan, double thickness, int segments, stl_mesh_t *ret, char *err, size_t errsz)
{
	char why[512];
	if (plan_check_manufacturable(plan, why, sizeof why) < 0)
		return errmsg(err, errsz, -EDOM, "the plan is not manufacturable: %s", why);
	if (segments < 3 || segments > STL_MAX_SEGMENTS)
		return errmsg(err, errsz, -EINVAL, "segments %d: allowed 3..%d", segments, STL_MAX_SEGMENTS);
	int usable = usable_segments(plan->diameter);
	if (usable < 3)
		return errmsg(err, errsz, -EINVAL, "pits of %g mm are too small to model on the STL's 1 µm grid "
			      "(not even a triangle stays convex)", plan->diameter);
	if (segments > usable)
		return errmsg(err, errsz, -EINVAL, "%d segments are too many for %g mm pits: on the STL's 1 µm grid a "
			      "polygon of more than %d sides may fold in; give --segments %d or fewer", segments,
			      plan->diameter, usable, usable);
	int64_t W = llround(plan->width * UM_PER_MM), H = llround(plan->height * UM_PER_MM);
	if (W <= 0 || H <= 0 || W > (1ll << 30) || H > (1ll << 30))
		return errmsg(err, errsz, -EINVAL, "plate %g x %g mm: too large for an STL", plan->width, plan->height);

	size_t K = (size_t)segments, n_holes = 0;
	for (size_t i = 0; i < plan->n_pits; i++) {
		if (plan->pits[i].depth >= thickness)
			return errmsg(err, errsz, -EDOM, "pit %zu is %.3f mm deep, the plate only %.3f mm thick: "
				    "pass a larger --thickness", i, plan->pits[i].depth, thickness);
		n_holes += plan->pits[i].depth >= 1.0 / UM_PER_MM;
	}
	size_t n_pts = 4 + n_holes * K;
	_cleanup_free_ ipoint *pts = malloc(n_pts * sizeof *pts);
	_cleanup_free_ struct hole *holes = malloc((n_holes ? n_holes : 1) * sizeof *holes);
	_cleanup_free_ uint32_t *owner = malloc(n_pts * sizeof *owner);   /* hole of each point */
	if (!pts || !holes || !owner)
		return -ENOMEM;
	pts[0] = (ipoint){ 0, 0 }, pts[1] = (ipoint){ W, 0 }, pts[2] = (ipoint){ W, H }, pts[3] = (ipoint){ 0, H };
	for (int i = 0; i < 4; i++)
		owner[i] = UINT32_MAX;
	/* corners at half-step angles, so no corner of a pit on the margin's line
	 * touches the plate's edge */
	double radius = plan->diameter / 2 * UM_PER_MM;
	size_t h = 0;
	for (size_t i = 0; i < plan->n_pits; i++) {
		const pit_t *pit = &plan->pits[i];
		if (pit->depth < 1.0 / UM_PER_MM)
			continue;
		holes[h] = (struct hole){ (uint32_t)(4 + h * K), pit->depth };
		for (size_t k = 0; k < K; k++) {
			double a = 2 * M_PI * ((double)k + 0.5) / (double)K;
			ipoint q = { llround(pit->x * UM_PER_MM + radius * cos(a)), llround(pit->y * UM_PER_MM + radius * sin(a)) };
			if (q.x <= 0 || q.y <= 0 || q.x >= W || q.y >= H)
				return errmsg(err, errsz, -EDOM, "pit %zu touches the plate's edge: an STL needs a margin > 0", i);
			pts[holes[h].first + k] = q;
			owner[holes[h].first + k] = (uint32_t)h;
		}
		h++;
	}

	struct dt d = { .p = pts, .rng = 1 };
	uint32_t t0, t1;
	int r = dt_new(&d, 0, 1, 2, NO_TRI, 1, NO_TRI, &t0);
	if (r >= 0)
		r = dt_new(&d, 0, 2, 3, NO_TRI, NO_TRI, 0, &t1);
	for (size_t i = 4; r >= 0 && i < n_pts; i++)
		r = insert_point(&d, (uint32_t)i);
	free(d.stack);
	if (r < 0) {
		free(d.t);
		return errmsg(err, errsz, r, "cannot triangulate the plate's top face: %s", strerror(-r));
	}

	/* the triangles made of one hole's corners must tile it exactly */
	_cleanup_free_ int64_t *hole_area = calloc(n_holes ? n_holes : 1, sizeof *hole_area);
	_cleanup_free_ bool *inside = calloc(d.n, sizeof *inside);
	if (!hole_area || !inside) {
		free(d.t);
		return -ENOMEM;
	}
	for (size_t i = 0; i < d.n; i++) {
		const uint32_t *v = d.t[i].v;
		uint32_t o = owner[v[0]];
		if (o != UINT32_MAX && owner[v[1]] == o && owner[v[2]] == o) {
			inside[i] = true;
			hole_area[o] += orient(pts[v[0]], pts[v[1]], pts[v[2]]);
		}
	}
	for (size_t k = 0; k < n_holes; k++) {
		int64_t area = 0;
		for (size_t i = 0; i < K; i++)
			area += orient(pts[holes[k].first], pts[holes[k].first + i], pts[holes[k].first + (i + 1) % K]);
		if (area != hole_area[k]) {
			free(d.t);
			return errmsg(err, errsz, -EDOM, "pit polygon %zu is not an edge set of the top face's triangulation "
				    "(walls too thin for %d segments?)", k, segments);
		}
	}

	stl_mesh_t mesh = { .n_holes = n_holes };
	struct mesh_builder b = { .m = &mesh };
	float a[3], c[3], e[3], f[3];
	for (size_t i = 0; i < d.n; i++) {
		if (inside[i])
			continue;
		vertex(a, pts[d.t[i].v[0]], thickness);
		vertex(c, pts[d.t[i].v[1]], thickness);
		vertex(e, pts[d.t[i].v[2]], thickness);
		add_tri(&b, a, c, e);
	}
	free(d.t);
	for (size_t k = 0; k < n_holes; k++) {
		double floor_z = thickness - holes[k].depth;
		float first[3];
		vertex(first, pts[holes[k].first], floor_z);
		for (size_t i = 0; i < K; i++) {
			ipoint p0 = pts[holes[k].first + i], p1 = pts[holes[k].first + (i + 1) % K];
			vertex(a, p0, thickness), vertex(c, p1, thickness);
			vertex(e, p1, floor_z), vertex(f, p0, floor_z);
			add_tri(&b, a, c, e); /* wall, facing into the pit */
			add_tri(&b, a, e, f);
			if (i >= 1 && i + 1 < K)
				add_tri(&b, first, f, e); /* floor, facing up */
		}
	}
	/* sides (facing out) and bottom (facing down) */
	for (int i = 0; i < 4; i++) {
		ipoint p0 = pts[i], p1 = pts[(i + 1) % 4];
		vertex(a, p1, thickness), vertex(c, p0, thickness), vertex(e, p0, 0), vertex(f, p1, 0);
		add_tri(&b, a, c, e);
		add_tri(&b, a, e, f);
	}
	float c0[3], c1[3], c2[3], c3[3];
	vertex(c0, pts[0], 0), vertex(c1, pts[1], 0), vertex(c2, pts[2], 0), vertex(c3, pts[3], 0);
	add_tri(&b, c0, c2, c1);
	add_tri(&b, c0, c3, c2);
	if (b.r < 0) {
		stl_mesh_free(&mesh);
		return b.r;
	}
	*ret = mesh;
	return 0;
}

void stl_mesh_free(stl_mesh_t *m)
{
	free(m->tri);
	*m = (stl_mesh_t){ 0 };
}

static void put_float(unsigned char *p, float v)
{
	uint32_t u;
	memcpy(&u, &v, 4);
	p[0] = (unsigned char)u, p[1] = (unsigned char)(u >> 8), p[2] = (unsigned char)(u >> 16), p[3] = (unsigned char)(u >> 24);
}

int stl_write(const stl_mesh_t *m, const char *path)
{
	if (m->n_tri > UINT32_MAX)
		return -E2BIG;
	size_t len = 84 + 50 * m->n_tri;
	_cleanup_free_ unsigned char *buf = calloc(1, len);
	if (!buf)
		return -ENOMEM;
	snprintf((char *)buf, 80, "pitmill plate, %zu pits", m->n_holes);
	uint32_t n = (uint32_t)m->n_tri;
	buf[80] = (unsigned char)n, buf[81] = (unsigned char)(n >> 8), buf[82] = (unsigned char)(n >> 16),
	buf[83] = (unsigned char)(n >> 24);
	for (size_t i = 0; i < m->n_tri; i++) {
		unsigned char *p = buf + 84 + 50 * i;
		const float (*v)[3] = m->tri[i];
		/* unit normal from the corners' order (right-hand rule) */
		double u[3], w[3], nn[3];
		for (int k = 0; k < 3; k++)
			u[k] = v[1][k] - v[0][k], w[k] = v[2][k] - v[0][k];
		nn[0] = u[1] * w[2] - u[2] * w[1];
		nn[1] = u[2] * w[0] - u[0] * w[2];
		nn[2] = u[0] * w[1] - u[1] * w[0];
		double l = sqrt(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]);
		for (int k = 0; k < 3; k++)
			put_float(p + 4 * k, (float)(l > 0 ? nn[k] / l : 0));
		for (int c = 0; c < 3; c++)
			for (int k = 0; k < 3; k++)
				put_float(p + 12 + 12 * c + 4 * k, v[c][k]);
	}
	return write_output_file(path, buf, len, 0644);
}
