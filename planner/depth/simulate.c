/*
 * simulate.c — preview and pit-map rendering (simulate.h).
 *
 * Both pictures are a background with one stamp per pit. A stamp touches
 * only the pixels within its radius of the pit centre; since pits are at
 * least diameter + wall apart, stamps of radius (diameter + wall) / 2 never
 * overlap. Disc edges are anti-aliased by the distance of the pixel centre
 * to the rim in pixels (a linear ramp one pixel wide).
 */
#include "planner/depth/simulate.h"
#include "planner/image/image.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

#define SIMULATE_MAX_PIXELS (16u << 20)

static int plate_raster(const plan_t *plan, double mm_per_pixel, raster_t *out)
{
	double px = mm_per_pixel > 0 ? mm_per_pixel : plan->diameter / 8;
	if (plan->width / px * (plan->height / px) > SIMULATE_MAX_PIXELS)
		px = sqrt(plan->width * plan->height / SIMULATE_MAX_PIXELS);
	size_t w = (size_t)MAX(1.0, ceil(plan->width / px)), h = (size_t)MAX(1.0, ceil(plan->height / px));
	int r = raster_alloc(out, w, h);
	if (r < 0)
		return r;
	out->x0 = 0;
	out->y1 = plan->height;
	out->sx = plan->width / (double)w;
	out->sy = plan->height / (double)h;
	return 0;
}

/* Calls stamp(pixel value, distance to the centre in mm, ud) for every
 * pixel within `radius` of (x, y). */
static void stamp_pixels(raster_t *r, double x, double y, double radius,
			 float (*stamp)(float v, double dx, double dy, void *ud), void *ud)
{
	long i0 = (long)floor((x - radius - r->x0) / r->sx), i1 = (long)ceil((x + radius - r->x0) / r->sx);
	long j0 = (long)floor((r->y1 - y - radius) / r->sy), j1 = (long)ceil((r->y1 - y + radius) / r->sy);
	for (long j = MAX(j0, 0L); j <= MIN(j1, (long)r->height - 1); j++)
		for (long i = MAX(i0, 0L); i <= MIN(i1, (long)r->width - 1); i++) {
			double cx, cy;
			raster_pixel_centre(r, (size_t)i, (size_t)j, &cx, &cy);
			if (hypot(cx - x, cy - y) <= radius) {
				float *v = &r->v[(size_t)j * r->width + (size_t)i];
				*v = stamp(*v, cx - x, cy - y, ud);
			}
		}
}

typedef struct disc {
	double radius, pixel, value, background;
} disc_t;

static float stamp_disc(float v, double dx, double dy, void *ud)
{
	const disc_t *d = ud;
	double inside = CLAMP((d->radius - hypot(dx, dy)) / d->pixel + 0.5, 0.0, 1.0);
	return (float)(d->background + inside * (d->value - d->background));
}

typedef struct sprite_stamp {
	const raster_t *lo, *hi;  /* the sprites either side in depth */
	double t;                 /* blend: (1 - t) lo + t hi */
	double side;              /* mm a sprite spans */
} sprite_stamp_t;

static double sprite_at(const raster_t *s, double dx, double dy, double side)
{
	raster_t view = *s;
	view.x0 = -side / 2;
	view.y1 = side / 2;
	view.sx = side / (double)s->width;
	view.sy = side / (double)s->height;
	return raster_sample(&view, dx, dy);
}

static float stamp_sprite(float v, double dx, double dy, void *ud)
{
	const sprite_stamp_t *s = ud;
	return (float)((1 - s->t) * sprite_at(s->lo, dx, dy, s->side) + s->t * sprite_at(s->hi, dx, dy, s->side));
}

static void free_sprites(raster_t *sprites, size_t n)
{
	for (size_t i = 0; i < n; i++)
		raster_free(&sprites[i]);
}

int simulate_preview(const plan_t *plan, const material_t *m, double mm_per_pixel, raster_t *out, char *err,
		     size_t errsz)
{
	int r = plate_raster(plan, mm_per_pixel, out);
	if (r < 0)
		return r;
	const double a0 = m->albedo[0], pit_area = M_PI * plan->diameter * plan->diameter / 4;
	for (size_t p = 0; p < out->width * out->height; p++)
		out->v[p] = (float)a0;

	raster_t sprites[MATERIAL_MAX_SPRITES];
	for (size_t s = 0; s < m->n_sprites; s++) {
		image_source_t src = { .path = m->sprite_path[s], .fd = -1 };
		image_limits_t lim = { .max_pixels = 4u << 20 };
		if ((r = image_load_luminance(&src, &lim, &sprites[s], NULL, err, errsz)) < 0) {
			free_sprites(sprites, s);
			raster_free(out);
			return r;
		}
	}
	const double stamp_radius = (plan->diameter + plan->wall) / 2;
	for (size_t i = 0; i < plan->n_pits; i++) {
		const pit_t *pit = &plan->pits[i];
		if (m->n_sprites > 0) {
			size_t hi = 0;
			while (hi + 1 < m->n_sprites && m->sprite_depth[hi] < pit->depth)
				hi++;
			size_t lo = hi > 0 && m->sprite_depth[hi] >= pit->depth ? hi - 1 : hi;
			double span = m->sprite_depth[hi] - m->sprite_depth[lo];
			sprite_stamp_t st = { &sprites[lo], &sprites[hi],
					      span > 0 ? CLAMP((pit->depth - m->sprite_depth[lo]) / span, 0.0, 1.0) : 0,
					      sqrt(m->cell_area) };
			stamp_pixels(out, pit->x, pit->y, stamp_radius, stamp_sprite, &st);
		} else {
			double area = pit->area > 0 ? pit->area : plan->width * plan->height / (double)plan->n_pits;
			double inside = (pit->albedo * area - a0 * (area - pit_area)) / pit_area;
			disc_t d = { plan->diameter / 2, out->sx, CLAMP(inside, 0.0, a0), a0 };
			stamp_pixels(out, pit->x, pit->y, stamp_radius, stamp_disc, &d);
		}
	}
	free_sprites(sprites, m->n_sprites);
	return 0;
}

int simulate_pitmap(const plan_t *plan, double mm_per_pixel, raster_t *out)
{
	int r = plate_raster(plan, mm_per_pixel, out);
	if (r < 0)
		return r;
	for (size_t p = 0; p < out->width * out->height; p++)
		out->v[p] = 1;
	for (size_t i = 0; i < plan->n_pits; i++) {
		/* even steps of perceived grey: 0.9 (sRGB) at the surface, black at max_depth */
		double t = plan->max_depth > 0 ? plan->pits[i].depth / plan->max_depth : 0;
		disc_t d = { plan->diameter / 2, out->sx, srgb_to_linear(0.9 * (1 - CLAMP(t, 0.0, 1.0))), 1 };
		stamp_pixels(out, plan->pits[i].x, plan->pits[i].y, plan->diameter / 2 + out->sx, stamp_disc, &d);
	}
	return 0;
}

int simulate_write_preview(const plan_t *plan, const material_t *material, const char *path, char *err, size_t errsz)
{
	_cleanup_raster_ raster_t img = { 0 };
	int r = simulate_preview(plan, material, 0, &img, err, errsz);
	if (r < 0)
		return r;
	return image_write_png(path, img.v, img.width, img.height, 1, err, errsz);
}

int simulate_write_pitmap(const plan_t *plan, const char *path, char *err, size_t errsz)
{
	_cleanup_raster_ raster_t img = { 0 };
	int r = simulate_pitmap(plan, 0, &img);
	if (r < 0)
		return r;
	return image_write_png(path, img.v, img.width, img.height, 1, err, errsz);
}
