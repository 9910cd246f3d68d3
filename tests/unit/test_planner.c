/*
 * test_planner.c — planner_run() end to end on a small image, and the
 * stages compare uses: the same pits with cell-mean and fit depths.
 */
#include "common/macro.h"
#include "planner/image/errmap.h"
#include "planner/image/image.h"
#include "planner/planner.h"
#include "planner/depth/simulate.h"
#include "tests/harness.h"

#include <stdlib.h>

/* A 96 x 64 image: a dark disc on a ramp, with stripes. */
static const char *make_image(void)
{
	static char path[1024];
	float v[96 * 64];
	for (int j = 0; j < 64; j++)
		for (int i = 0; i < 96; i++) {
			double x = i / 96.0, y = j / 64.0, val = 0.2 + 0.6 * x + 0.1 * sin(40 * y);
			if (hypot(x - 0.3, y - 0.5) < 0.2)
				val = 0.05;
			v[j * 96 + i] = (float)CLAMP(val, 0.0, 1.0);
		}
	snprintf(path, sizeof path, "%s/small.png", harness_tmpdir());
	char err[256];
	return image_write_png(path, v, 96, 64, 1, err, sizeof err) == 0 ? path : NULL;
}

static void small_options(planner_options_t *o)
{
	static char materials[1024];
	const char *src = getenv("PITMILL_SOURCE");
	snprintf(materials, sizeof materials, "%s/etc/materials/wood.material", src ? src : ".");
	planner_options_init(o);
	o->material = materials;
	o->width = 40;
	o->height = 30;
	o->margin = 2;
	o->n_pits = 500;
	o->iterations = 8;
	o->lambda = 2;
}

TEST(planner_run_makes_a_complete_manufacturable_plan)
{
	const char *image = make_image();
	ASSERT(image);
	planner_options_t o;
	small_options(&o);
	char preview[1100], pitmap[1100], err[1024] = "";
	snprintf(preview, sizeof preview, "%s/preview.png", harness_tmpdir());
	snprintf(pitmap, sizeof pitmap, "%s/pitmap.png", harness_tmpdir());
	o.preview_path = preview;
	o.pitmap_path = pitmap;
	image_source_t src = { .path = image, .fd = -1 };
	_cleanup_plan_ plan_t plan;
	int r = planner_run(&o, &src, NULL, &plan, err, sizeof err);
	EXPECT_MSG(r == 0, "planner_run: %s", err);
	ASSERT(r == 0);
	EXPECT_INT_EQ(plan_check_manufacturable(&plan, err, sizeof err), 0);
	EXPECT(plan.n_pits >= 450 && plan.n_pits <= 550);
	EXPECT_STR_EQ(plan.material, "wood");
	EXPECT_STR_EQ(plan.method, "ccpd");
	EXPECT(plan.n_table >= 2 && plan.table_depth[0] == 0);
	EXPECT(plan.cell_area > 0 && plan.max_depth > 0 && plan.plunge_feed > 0 && plan.spindle_rpm > 0);
	EXPECT_NEAR(plan.lambda, 2, 0);
	EXPECT(plan.metrics_json && strstr(plan.metrics_json, "rmse_eye_0.5") && strstr(plan.metrics_json, "delta_x"));
	double area = 0, dark = 0, light = 0;
	size_t n_dark = 0, n_light = 0;
	for (size_t i = 0; i < plan.n_pits; i++) {
		const pit_t *p = &plan.pits[i];
		area += p->area;
		EXPECT(p->albedo > 0.25 && p->albedo <= 0.5);
		EXPECT(p->depth >= 0 && p->depth <= plan.max_depth);
		/* the disc (image x 0.3, y 0.5 -> plate) is deep, the bright right side shallow */
		if (hypot(p->x - (2 + 0.3 * 36), p->y - 15) < 3) {
			dark += p->depth;
			n_dark++;
		} else if (p->x > 34) {
			light += p->depth;
			n_light++;
		}
	}
	EXPECT_NEAR(area, 36 * 26, 1e-6); /* cells tile the working rectangle */
	ASSERT(n_dark > 0 && n_light > 0);
	EXPECT_MSG(dark / n_dark > light / n_light + 0.3, "disc %.3f mm vs bright side %.3f mm", dark / n_dark,
		   light / n_light);
	/* the pictures were written and decode */
	raster_t pic;
	image_source_t ps = { .path = preview, .fd = -1 };
	EXPECT_OK(image_load_luminance(&ps, NULL, &pic, NULL, err, sizeof err));
	raster_free(&pic);
	ps.path = pitmap;
	EXPECT_OK(image_load_luminance(&ps, NULL, &pic, NULL, err, sizeof err));
	raster_free(&pic);
}

TEST(fit_beats_cell_mean_on_the_same_pits)
{
	const char *image = make_image();
	ASSERT(image);
	planner_options_t o;
	small_options(&o);
	char err[1024] = "";
	image_source_t src = { .path = image, .fd = -1 };
	planner_target_t t;
	ASSERT_OK(planner_prepare(&o, &src, NULL, &t, err, sizeof err));
	place_result_t placed = { 0 };
	int r = planner_place(&o, &t, NULL, &placed, err, sizeof err);
	EXPECT_MSG(r == 0, "%s", err);
	if (r == 0) {
		plan_t a, b;
		metrics_t ma, mb;
		ASSERT_OK(planner_finish(&o, &t, &placed, DEPTH_CELL_MEAN, NULL, &a, &ma, err, sizeof err));
		ASSERT_OK(planner_finish(&o, &t, &placed, DEPTH_FIT, NULL, &b, &mb, err, sizeof err));
		EXPECT_MSG(mb.rmse_eye_half < ma.rmse_eye_half, "fit %.5f vs cell-mean %.5f", mb.rmse_eye_half,
			   ma.rmse_eye_half);
		EXPECT(mb.ssim_eye_half >= ma.ssim_eye_half);
		for (size_t i = 0; i < b.n_pits; i++)
			EXPECT(b.pits[i].albedo >= t.albedo_lo - 1e-6 && b.pits[i].albedo <= t.albedo_hi + 1e-9);
		EXPECT_INT_EQ(a.n_pits, b.n_pits);
		EXPECT_NEAR(a.pits[7].x, b.pits[7].x, 0);
		plan_free(&a);
		plan_free(&b);
	}
	place_result_free(&placed);
	planner_target_free(&t);
}

TEST(planner_errors_name_what_is_wrong)
{
	planner_options_t o;
	small_options(&o);
	char err[1024];
	_cleanup_plan_ plan_t plan;
	image_source_t missing = { .path = "/nonexistent/photo.png", .fd = -1 };
	EXPECT(planner_run(&o, &missing, NULL, &plan, err, sizeof err) < 0);
	EXPECT(strstr(err, "/nonexistent/photo.png"));
	image_source_t junk = { .fd = -1, .data = "not an image", .size = 12, .name = "upload" };
	EXPECT(planner_run(&o, &junk, NULL, &plan, err, sizeof err) == -EINVAL);
	EXPECT(strstr(err, "upload"));
	o.material = "no-such-material";
	EXPECT(planner_run(&o, &junk, NULL, &plan, err, sizeof err) == -ENOENT);
	EXPECT(strstr(err, "no-such-material"));
	small_options(&o);
	o.margin = 20;
	EXPECT(planner_run(&o, &junk, NULL, &plan, err, sizeof err) == -EINVAL);
	EXPECT(strstr(err, "margin"));
	small_options(&o);
	o.n_pits = 5000; /* cannot fit 0.8 mm pits 1 mm apart in 36 x 26 mm */
	const char *image = make_image();
	image_source_t src = { .path = image, .fd = -1 };
	EXPECT(planner_run(&o, &src, NULL, &plan, err, sizeof err) < 0);
	EXPECT_MSG(strstr(err, "5000 pits do not fit"), "%s", err);
}

/* One pit per 2 x 2 mm cell on a 10 x 10 mm plate, depths rising left to right. */
static void grid_plan(plan_t *plan, const material_t *m)
{
	plan_init(plan);
	plan->width = plan->height = 10;
	plan->margin = 0;
	plan->diameter = 0.8;
	plan->wall = 0.2;
	plan->max_depth = m->max_depth;
	plan->n_pits = 25;
	plan->pits = calloc(25, sizeof *plan->pits);
	depth_cell_model_t dm = { m, 0.8 };
	for (int k = 0; k < 25; k++) {
		pit_t *p = &plan->pits[k];
		p->x = 1 + 2 * (k % 5);
		p->y = 1 + 2 * (k / 5);
		p->area = 4;
		p->depth = 0.4 * (k % 5);
		p->albedo = depth_albedo_of(&dm, 4, p->depth);
	}
}

TEST(preview_procedural_sprites_average_to_the_pit_albedo)
{
	material_t m;
	char err[512], path[1024];
	const char *src = getenv("PITMILL_SOURCE");
	snprintf(path, sizeof path, "%s/etc/materials/wood.material", src ? src : ".");
	ASSERT_OK(material_load(&m, path, err, sizeof err));
	_cleanup_plan_ plan_t plan;
	grid_plan(&plan, &m);
	raster_t img;
	ASSERT_OK(simulate_preview(&plan, &m, 0.05, &img, err, sizeof err));
	for (int k = 0; k < 25; k++) { /* mean over the pit's 2 x 2 mm cell */
		double s = 0;
		size_t n = 0;
		for (size_t j = 0; j < img.height; j++)
			for (size_t i = 0; i < img.width; i++) {
				double x, y;
				raster_pixel_centre(&img, i, j, &x, &y);
				if (fabs(x - plan.pits[k].x) < 1 && fabs(y - plan.pits[k].y) < 1) {
					s += raster_at(&img, i, j);
					n++;
				}
			}
		EXPECT_NEAR(s / (double)n, plan.pits[k].albedo, 2e-3);
	}
	raster_free(&img);
	/* the pit map is darker for deeper pits and white between them */
	ASSERT_OK(simulate_pitmap(&plan, 0.05, &img));
	EXPECT(raster_sample(&img, 1, 1) > raster_sample(&img, 9, 1));
	EXPECT_NEAR(raster_sample(&img, 2, 2), 1.0, 1e-6);
	raster_free(&img);
}

TEST(preview_composites_the_materials_own_sprites)
{
	/* two 8 x 8 sprites: uniform 0.4 at depth 0 and 0.1 at depth 1 */
	char dir[1024], err[512];
	snprintf(dir, sizeof dir, "%s", harness_tmpdir());
	float px[64];
	for (int k = 0; k < 2; k++) {
		char p[1100];
		for (int i = 0; i < 64; i++)
			px[i] = k ? 0.1f : 0.4f;
		snprintf(p, sizeof p, "%s/s%d.png", dir, k);
		ASSERT_OK(image_write_png(p, px, 8, 8, 1, err, sizeof err));
	}
	char text[512], file[1100];
	snprintf(text, sizeof text,
		 "name = s\ncell_area = 1\npit_diameter = 0.8\nmax_depth = 1.6\nplunge_feed = 1\nspindle_rpm = 1\n"
		 "sample = 0 0.5\nsample = 2 0.2\nsprite = 0 s0.png\nsprite = 1 s1.png\n");
	snprintf(file, sizeof file, "%s/s.material", dir);
	material_t m;
	ASSERT_OK(material_parse(&m, text, strlen(text), file, err, sizeof err));
	_cleanup_plan_ plan_t plan;
	grid_plan(&plan, &m);
	raster_t img;
	ASSERT_OK(simulate_preview(&plan, &m, 0.05, &img, err, sizeof err));
	/* depth 0 -> sprite 0, depth 0.4 -> 60/40 blend, depth 1.2 -> beyond the last: sprite 1 */
	EXPECT_NEAR(raster_sample(&img, 1, 1), 0.4, 5e-3);
	EXPECT_NEAR(raster_sample(&img, 3, 1), 0.6 * 0.4 + 0.4 * 0.1, 5e-3);
	EXPECT_NEAR(raster_sample(&img, 7, 1), 0.1, 5e-3);
	EXPECT_NEAR(raster_sample(&img, 2, 2), 0.5, 1e-6); /* between stamps: the bare surface */
	raster_free(&img);
	/* a sprite that cannot be read is an error naming it */
	snprintf(text, sizeof text,
		 "name = s\ncell_area = 1\npit_diameter = 0.8\nmax_depth = 1.6\nplunge_feed = 1\nspindle_rpm = 1\n"
		 "sample = 0 0.5\nsample = 2 0.2\nsprite = 0 missing.png\n");
	ASSERT_OK(material_parse(&m, text, strlen(text), file, err, sizeof err));
	EXPECT(simulate_preview(&plan, &m, 0.05, &img, err, sizeof err) < 0);
	EXPECT(strstr(err, "missing.png"));
}

TEST(clamped_counts_only_wishes_beyond_reach)
{
	/* pure black and pure white halves on equal-area (ccpd) cells: every
	 * wish is exactly at an end of the reachable range, which the
	 * single-precision image puts a few 1e-9 off it; none is clamped */
	static float v[64 * 48];
	for (int j = 0; j < 48; j++)
		for (int i = 0; i < 64; i++)
			v[j * 64 + i] = i < 32 ? 0.0f : 1.0f;
	char path[1100], err[1024] = "";
	snprintf(path, sizeof path, "%s/halves.png", harness_tmpdir());
	ASSERT_OK(image_write_png(path, v, 64, 48, 1, err, sizeof err));
	planner_options_t o;
	small_options(&o);
	o.n_pits = 0;
	o.tone = TONE_LINEAR;
	o.depth = DEPTH_CELL_MEAN;
	image_source_t src = { .path = path, .fd = -1 };
	_cleanup_plan_ plan_t plan;
	ASSERT_OK(planner_run(&o, &src, NULL, &plan, err, sizeof err));
	const char *c = plan.metrics_json ? strstr(plan.metrics_json, "\"clamped\":") : NULL;
	ASSERT(c);
	EXPECT_MSG(atoi(c + strlen("\"clamped\":")) == 0, "%.40s of %zu pits", c, plan.n_pits);
}

static double mean_error_at(const raster_t *e, const place_result_t *r)
{
	double s = 0;
	for (size_t i = 0; i < r->n; i++)
		s += raster_sample(e, r->x[i], r->y[i]);
	return s / (double)r->n;
}

/* λ counts in units of the image's mean E: the same λ on an E three times
 * as large (a higher-contrast tone map, another material's range) places
 * the very same pits, and the default λ visibly moves them off the edges.
 * With raw E (≈ 0.02 here) exp(-4 E) was flat and λ did next to nothing. */
TEST(planner_lambda_counts_in_units_of_mean_error)
{
	const char *image = make_image();
	ASSERT(image);
	planner_options_t o;
	small_options(&o);
	planner_options_t defaults;
	planner_options_init(&defaults);
	o.lambda = defaults.lambda;
	char err[1024] = "";
	image_source_t src = { .path = image, .fd = -1 };
	planner_target_t t;
	ASSERT_OK(planner_prepare(&o, &src, NULL, &t, err, sizeof err));
	ASSERT(t.error_scale > 0);
	EXPECT_NEAR(t.error_scale, errmap_scale(&t.errmap), 0);
	_cleanup_place_result_ place_result_t a = { 0 }, b = { 0 }, flat = { 0 };
	ASSERT_OK(planner_place(&o, &t, NULL, &a, err, sizeof err));
	for (size_t k = 0; k < t.errmap.width * t.errmap.height; k++)
		t.errmap.v[k] *= 3;
	t.error_scale = errmap_scale(&t.errmap);
	ASSERT_OK(planner_place(&o, &t, NULL, &b, err, sizeof err));
	ASSERT(a.n == b.n);
	size_t same = 0;
	for (size_t i = 0; i < a.n; i++)
		same += fabs(a.x[i] - b.x[i]) < 1e-6 && fabs(a.y[i] - b.y[i]) < 1e-6;
	EXPECT_INT_EQ(same, a.n);
	o.lambda = 0;
	ASSERT_OK(planner_place(&o, &t, NULL, &flat, err, sizeof err));
	const double e_default = mean_error_at(&t.errmap, &a), e_zero = mean_error_at(&t.errmap, &flat);
	EXPECT_MSG(e_default <= 0.75 * e_zero, "mean E at pits %g at the default λ, %g at λ = 0", e_default, e_zero);
	planner_target_free(&t);
}
