/*
 * test_tone.c — tone mapping into a material's range, the error map E of
 * eq. 3-4 against brute force, and laying an image onto the plate.
 */
#include "common/macro.h"
#include "planner/image/errmap.h"
#include "planner/image/fit.h"
#include "planner/image/tone.h"
#include "tests/harness.h"

#include <math.h>
#include <stdlib.h>

/* Left half dark (0.01), right half bright (1.0), both with a +-10 %
 * checker texture of period 4 pixels: 7 stops of range, fine detail in both. */
static void hdr_scene(raster_t *r, size_t w, size_t h)
{
	raster_alloc(r, w, h);
	for (size_t j = 0; j < h; j++)
		for (size_t i = 0; i < w; i++) {
			double base = i < w / 2 ? 0.01 : 1.0, tex = ((i / 2 + j / 2) % 2) ? 1.1 : 0.9;
			r->v[j * w + i] = (float)(base * tex);
		}
}

/* The texture's log-contrast in the dark half, away from the boundary. */
static double dark_texture_contrast(const raster_t *r)
{
	double s = 0, s2 = 0;
	size_t n = 0;
	for (size_t j = 8; j < r->height - 8; j++)
		for (size_t i = 8; i < r->width / 2 - 8; i++, n++) {
			double l = log(raster_at(r, i, j));
			s += l;
			s2 += l * l;
		}
	return sqrt(MAX(s2 / (double)n - (s / (double)n) * (s / (double)n), 0.0));
}

TEST(linear_tone_maps_min_and_max_onto_the_range)
{
	raster_t r;
	hdr_scene(&r, 64, 32);
	ASSERT_OK(tone_map(&r, TONE_LINEAR, 0.25, 0.5));
	float lo = 1, hi = 0;
	for (size_t i = 0; i < 64 * 32; i++) {
		lo = MIN(lo, r.v[i]);
		hi = MAX(hi, r.v[i]);
	}
	EXPECT_NEAR(lo, 0.25, 1e-6);
	EXPECT_NEAR(hi, 0.5, 1e-6);
	EXPECT_INT_EQ(tone_map(&r, TONE_LINEAR, 0.5, 0.25), -EINVAL);
	raster_free(&r);
}

TEST(local_tone_keeps_detail_that_linear_crushes)
{
	raster_t lin, loc;
	hdr_scene(&lin, 128, 64);
	hdr_scene(&loc, 128, 64);
	double original = dark_texture_contrast(&lin);
	ASSERT_OK(tone_map(&lin, TONE_LINEAR, 0.25, 0.5));
	ASSERT_OK(tone_map(&loc, TONE_LOCAL, 0.25, 0.5));
	for (size_t i = 0; i < 128 * 64; i++)
		EXPECT(loc.v[i] >= 0.25f && loc.v[i] <= 0.5f);
	double c_lin = dark_texture_contrast(&lin), c_loc = dark_texture_contrast(&loc);
	/* linear leaves the dark texture a fraction of a percent; local keeps a
	 * good part of it, and never amplifies it */
	EXPECT_MSG(c_loc > 3 * c_lin, "local %.4f vs linear %.4f", c_loc, c_lin);
	EXPECT_LE(c_loc, original + 1e-6);
	/* and the halves keep their order */
	EXPECT(raster_at(&loc, 10, 10) < raster_at(&loc, 100, 10));
	raster_free(&lin);
	raster_free(&loc);
}

TEST(error_map_matches_brute_force)
{
	raster_t img, E;
	const size_t w = 23, h = 17;
	raster_alloc(&img, w, h);
	img.sx = 0.5;
	img.sy = 0.7; /* non-square pixels: the disc is round in mm */
	img.y1 = (double)h * img.sy;
	for (size_t p = 0; p < w * h; p++)
		img.v[p] = (float)(0.5 + 0.5 * sin(0.91 * (double)p * (double)(p % 7)));
	const double radius = 1.6;
	ASSERT_OK(errmap_compute(&img, radius, &E));
	for (size_t j = 0; j < h; j++)
		for (size_t i = 0; i < w; i++) {
			double s = 0, n = 0;
			for (size_t jj = 0; jj < h; jj++)
				for (size_t ii = 0; ii < w; ii++) {
					double dx = ((double)ii - (double)i) * img.sx, dy = ((double)jj - (double)j) * img.sy;
					if (dx * dx + dy * dy <= radius * radius) {
						s += raster_at(&img, ii, jj);
						n++;
					}
				}
			double A = s / n, v = 0;
			for (size_t jj = 0; jj < h; jj++)
				for (size_t ii = 0; ii < w; ii++) {
					double dx = ((double)ii - (double)i) * img.sx, dy = ((double)jj - (double)j) * img.sy;
					if (dx * dx + dy * dy <= radius * radius)
						v += (A - raster_at(&img, ii, jj)) * (A - raster_at(&img, ii, jj));
				}
			EXPECT_NEAR(raster_at(&E, i, j), sqrt(v / n), 1e-5);
		}
	EXPECT_NEAR(E.sx, img.sx, 0);
	EXPECT_INT_EQ(errmap_compute(&img, 0, &E), -EINVAL);
	raster_free(&E);
	raster_free(&img);
}

TEST(fit_contain_cover_stretch_place_the_image)
{
	raster_t img, out;
	raster_alloc(&img, 20, 10); /* 2:1, left half 0.2, right half 0.8 */
	for (size_t j = 0; j < 10; j++)
		for (size_t i = 0; i < 20; i++)
			img.v[j * 20 + i] = i < 10 ? 0.2f : 0.8f;
	/* onto a 10 x 10 mm square at (5, 5) */
	ASSERT_OK(fit_image(&img, FIT_CONTAIN, 5, 5, 15, 15, 0.5, 0.25, 0.25, 1u << 20, &out));
	EXPECT_INT_EQ(out.width, 40);
	EXPECT_INT_EQ(out.height, 40);
	EXPECT_NEAR(out.x0, 5, 1e-12);
	EXPECT_NEAR(out.y1, 15, 1e-12);
	EXPECT_NEAR(raster_sample(&out, 7, 14.5), 0.5, 1e-6); /* above the image: fill */
	EXPECT_NEAR(raster_sample(&out, 7, 10), 0.2, 1e-6);
	EXPECT_NEAR(raster_sample(&out, 13, 10), 0.8, 1e-6);
	EXPECT_NEAR(raster_sample(&out, 13, 5.5), 0.5, 1e-6);
	raster_free(&out);
	/* cover: the image's middle half fills the square, no fill anywhere */
	ASSERT_OK(fit_image(&img, FIT_COVER, 5, 5, 15, 15, 0.5, 0.25, 0.25, 1u << 20, &out));
	EXPECT_NEAR(raster_sample(&out, 6, 14.5), 0.2, 1e-6);
	EXPECT_NEAR(raster_sample(&out, 14, 5.5), 0.8, 1e-6);
	raster_free(&out);
	/* stretch: halves split the square at x = 10 */
	ASSERT_OK(fit_image(&img, FIT_STRETCH, 5, 5, 15, 15, 0.5, 0.25, 0.25, 1u << 20, &out));
	EXPECT_NEAR(raster_sample(&out, 9.5, 14.5), 0.2, 1e-6);
	EXPECT_NEAR(raster_sample(&out, 10.5, 5.5), 0.8, 1e-6);
	/* area-weighted: the mean is preserved */
	double s = 0;
	for (size_t p = 0; p < out.width * out.height; p++)
		s += out.v[p];
	EXPECT_NEAR(s / (double)(out.width * out.height), 0.5, 1e-6);
	raster_free(&out);
	/* the pixel budget wins over the requested resolution */
	ASSERT_OK(fit_image(&img, FIT_STRETCH, 0, 0, 100, 100, 0.5, 0.01, 0.01, 1000, &out));
	EXPECT(out.width * out.height <= 1000);
	raster_free(&out);
	raster_free(&img);
}

/* A flat image shows its own tone under both operators: white leaves the
 * plate bare (a_max), black is the deepest (a_min), grey in between; and
 * the range it uses is none. Both used to give every pixel the middle of
 * the range, so white and black made the same plate. */
TEST(flat_images_keep_their_own_tone)
{
	static const struct { float y; double expect; } cases[] = { { 1, 0.5 }, { 0, 0.25 }, { 0.5f, 0.375 } };
	for (int op = 0; op < 2; op++)
		for (size_t c = 0; c < ARRAY_SIZE(cases); c++) {
			_cleanup_raster_ raster_t r = { 0 };
			ASSERT_OK(raster_alloc(&r, c == 2 ? 1 : 20, c == 2 ? 1 : 10)); /* and a 1 x 1 image */
			for (size_t i = 0; i < r.width * r.height; i++)
				r.v[i] = cases[c].y;
			ASSERT_OK(tone_map(&r, op ? TONE_LOCAL : TONE_LINEAR, 0.25, 0.5));
			for (size_t i = 0; i < r.width * r.height; i++)
				EXPECT_NEAR(r.v[i], cases[c].expect, 1e-6);
			EXPECT_NEAR(tone_range_used(&r, 0.25, 0.5), 0, 1e-9);
		}
	/* a full-range image uses (nearly) all of it */
	_cleanup_raster_ raster_t h = { 0 };
	hdr_scene(&h, 64, 32);
	ASSERT_OK(tone_map(&h, TONE_LINEAR, 0.25, 0.5));
	EXPECT(tone_range_used(&h, 0.25, 0.5) > 0.9);
}
