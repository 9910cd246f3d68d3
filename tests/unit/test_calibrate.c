/*
 * test_calibrate.c — calibration from pattern to material table.
 *
 * Photos are synthesised from a known albedo(depth) curve
 * (tests/calib_synth.h: the simulator's rendering of the pattern seen
 * through a camera with rotation, perspective, vignetting and noise). The recovered curve
 * must lie within 0.01 albedo RMS of the truth, and the material file it
 * writes must load and invert back to the depths.
 */
#include "common/fileio.h"
#include "common/macro.h"
#include "planner/calibrate/calibrate.h"
#include "planner/output/gcode.h"
#include "planner/image/image.h"
#include "planner/machine.h"
#include "planner/depth/simulate.h"
#include "tests/calib_synth.h"
#include "tests/harness.h"

#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <stdint.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define RS274 "/usr/bin/rs274"
#define RUN_TIMEOUT_S 60

/* ---------------------------------------------------------------- the truth and the camera */

/* Brighter at one depth than the one before: a measurement PAV must fix. */
static double truth_bump(double d)
{
	return synth_truth_smooth(d) + (fabs(d - 0.75) < 1e-9 ? 0.06 : 0);
}

static int small_layout(calib_layout_t *l, size_t rows_per_depth)
{
	return synth_layout(l, 9, rows_per_depth, 10);
}

static int load_photo(const char *path, raster_t *out)
{
	char err[256];
	image_source_t src = { .path = path, .fd = -1 };
	return image_load_luminance(&src, NULL, out, NULL, err, sizeof err);
}

/* The layout photographed by `cam`, decoded from its PNG like any photo. */
static int photograph(const calib_layout_t *l, double (*truth)(double), const synth_camera_t *cam, raster_t *photo,
		      double corners[CALIB_FIDUCIALS][2])
{
	char path[512];
	snprintf(path, sizeof path, "%s/photo.png", harness_tmpdir());
	int r = synth_photo(l, truth, cam, path, corners);
	return r < 0 ? r : load_photo(path, photo);
}

static void options_from_camera(const synth_camera_t *c, calib_measure_options_t *o)
{
	*o = (calib_measure_options_t){ .reference_albedo = c->reference_albedo, .vignette = CALIB_VIGNETTE_RADIAL };
	memcpy(o->reference, c->reference, sizeof o->reference);
}

/* ---------------------------------------------------------------- pieces */

TEST(pav_pools_adjacent_violators)
{
	double y[] = { 0.5, 0.4, 0.45, 0.3, 0.35, 0.2 };
	calib_pav_decreasing(y, NULL, ARRAY_SIZE(y));
	const double want[] = { 0.5, 0.425, 0.425, 0.325, 0.325, 0.2 };
	for (size_t i = 0; i < ARRAY_SIZE(y); i++)
		EXPECT_NEAR(y[i], want[i], 1e-12);
	/* weights pull a pooled block toward the heavier sample; a chain pools back */
	double z[] = { 0.3, 0.5, 0.4 }, w[] = { 1, 3, 1 };
	calib_pav_decreasing(z, w, 3);
	EXPECT_NEAR(z[0], (0.3 + 1.5) / 4, 1e-12);
	EXPECT_NEAR(z[1], z[0], 1e-12);
	EXPECT_NEAR(z[2], 0.4, 1e-12);
	double chain[] = { 0.3, 0.5, 0.6 };
	calib_pav_decreasing(chain, w, 3);
	for (int i = 0; i < 3; i++)
		EXPECT_NEAR(chain[i], (0.3 + 1.5 + 0.6) / 5, 1e-12);
	double mono[] = { 0.5, 0.5, 0.2 };
	calib_pav_decreasing(mono, NULL, 3);
	EXPECT_NEAR(mono[1], 0.5, 0);
	EXPECT_NEAR(mono[2], 0.2, 0);
}

TEST(homography_recovers_a_perspective_map)
{
	homography_t H = { { 9.7, 0.4, 120, -0.5, -10.2, 900, 0.002, -0.001, 1 } }, G, Ginv;
	double from[8][2], to[8][2];
	for (int i = 0; i < 8; i++) {
		from[i][0] = 5 + 30 * (i % 4) + (i / 4) * 3;
		from[i][1] = 2 + 40 * (i / 4) + (i % 2);
		ASSERT_OK(homography_apply(&H, from[i][0], from[i][1], &to[i][0], &to[i][1]));
	}
	ASSERT_OK(homography_fit((const double(*)[2])from, (const double(*)[2])to, 8, &G));
	double u, v, x, y;
	ASSERT_OK(homography_apply(&G, 17, 23, &u, &v));
	ASSERT_OK(homography_apply(&H, 17, 23, &x, &y));
	EXPECT_NEAR(u, x, 1e-6);
	EXPECT_NEAR(v, y, 1e-6);
	ASSERT_OK(homography_invert(&G, &Ginv));
	ASSERT_OK(homography_apply(&Ginv, u, v, &x, &y));
	EXPECT_NEAR(x, 17, 1e-6);
	EXPECT_NEAR(y, 23, 1e-6);
	/* three of four points in a line cannot fix a homography */
	const double line[4][2] = { { 0, 0 }, { 1, 1 }, { 2, 2 }, { 5, 0 } };
	EXPECT_INT_EQ(homography_fit(line, line, 4, &G), -EDOM);
	EXPECT_INT_EQ(homography_fit(line, line, 3, &G), -EINVAL);
}

TEST(layout_is_manufacturable_and_round_trips)
{
	_cleanup_calib_layout_ calib_layout_t l = { 0 }, back = { 0 };
	ASSERT_OK(small_layout(&l, 2));
	EXPECT_INT_EQ(l.n_pits, 9 * 2 * 10);
	/* depths ascend row by row; every depth has K rows of N pits */
	for (size_t i = 1; i < l.n_pits; i++)
		EXPECT(l.pits[i].depth_index >= l.pits[i - 1].depth_index && l.pits[i].y >= l.pits[i - 1].y - 1e-9);
	_cleanup_plan_ plan_t plan;
	ASSERT_OK(calib_layout_plan(&l, &plan));
	char err[512] = "";
	EXPECT_OK(plan_check_manufacturable(&plan, err, sizeof err));
	/* the depth-0 cells are bare surface, not pits */
	EXPECT_INT_EQ(plan.n_pits, l.n_pits - 2 * 10 + 3 * 7 + 19);

	char path[512];
	snprintf(path, sizeof path, "%s/layout.json", harness_tmpdir());
	ASSERT_OK(calib_layout_save(&l, path, err, sizeof err));
	ASSERT_OK(calib_layout_load(&back, path, err, sizeof err));
	EXPECT_INT_EQ(back.n_pits, l.n_pits);
	EXPECT_NEAR(back.width, l.width, 1e-9);
	EXPECT_NEAR(back.pits[57].x, l.pits[57].x, 1e-9);
	EXPECT_NEAR(back.depths[8], 2.0, 1e-12);

	/* a pit moved by hand makes it another pattern: refused, naming the pit */
	const char *text = "{\"version\": 1, \"material\": \"x\", \"plate\": {\"width\": 1, \"height\": 1, \"margin\": 1}}";
	EXPECT(calib_layout_from_json(&back, text, strlen(text), "bad.json", err, sizeof err) == -EINVAL);
	EXPECT(strstr(err, "bad.json") != NULL);
	_cleanup_free_ char *json = NULL;
	FILE *f = fopen(path, "r");
	ASSERT(f);
	json = calloc(1, 1 << 20);
	size_t n = fread(json, 1, (1 << 20) - 1, f);
	fclose(f);
	char *x = strstr(json, "\"pits\"");
	ASSERT(x && (x = strstr(x, "\"x\"")));
	x[6] = x[6] == '9' ? '8' : '9'; /* a digit of the first pit's x */
	EXPECT_INT_EQ(calib_layout_from_json(&back, json, n, "edited.json", err, sizeof err), -EINVAL);
	EXPECT_MSG(strstr(err, "pits[0]") != NULL, "message: %s", err);
}

TEST(pattern_options_are_checked)
{
	calib_pattern_options_t o;
	calib_pattern_options_init(&o);
	o.n_depths = 3;
	o.depths[0] = 0, o.depths[1] = 1, o.depths[2] = 2;
	calib_layout_t l = { 0 };
	char err[256];
	o.pitch = o.diameter;
	EXPECT_INT_EQ(calib_layout_make(&o, &l, err, sizeof err), -EINVAL);
	EXPECT(strstr(err, "pitch") != NULL);
	o.pitch = 1;
	o.depths[0] = 0.5;
	EXPECT_INT_EQ(calib_layout_make(&o, &l, err, sizeof err), -EINVAL);
	EXPECT(strstr(err, "first depth must be 0") != NULL);
	/* depths the program would round to 0.001 mm, or not drill at all */
	o.depths[0] = 0, o.depths[1] = 0.0004, o.depths[2] = 0.0008;
	EXPECT_INT_EQ(calib_layout_make(&o, &l, err, sizeof err), -EINVAL);
	EXPECT_MSG(strstr(err, "0.001 mm") != NULL, "%s", err);
	o.depths[1] = 1.0005, o.depths[2] = 2;
	EXPECT_INT_EQ(calib_layout_make(&o, &l, err, sizeof err), -EINVAL);
	o.depths[1] = 0.001, o.depths[2] = 0.002;
	calib_layout_free(&l);
	EXPECT_OK(calib_layout_make(&o, &l, err, sizeof err));
	calib_layout_free(&l);
}

TEST(pattern_gcode_drills_the_pattern)
{
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	ASSERT_OK(small_layout(&l, 2));
	_cleanup_plan_ plan_t plan;
	ASSERT_OK(calib_layout_plan(&l, &plan));
	plan.spindle_rpm = 10000;
	machine_t m;
	machine_init_grbl_default(&m);
	m.spindle_max = 24000;
	gcode_options_t o;
	gcode_options_init(&o);
	o.dialect = GCODE_LINUXCNC;
	_cleanup_gcode_program_ gcode_program_t prog = { 0 };
	char err[512] = "";
	ASSERT_OK(gcode_generate(&plan, &m, &o, &prog, err, sizeof err));
	/* every pit is drilled, each completing on a later line than the one before */
	EXPECT_INT_EQ(prog.n_pits, plan.n_pits);
	for (size_t i = 1; i < prog.n_pits; i++)
		EXPECT(prog.pit_line[i] != GCODE_NO_LINE && prog.pit_line[i] > prog.pit_line[i - 1]);
	EXPECT(strstr(prog.text, "G81") || strstr(prog.text, "G83"));
}

TEST(sheet_is_a_picture_of_the_layout)
{
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	ASSERT_OK(small_layout(&l, 2));
	char path[512], err[256];
	snprintf(path, sizeof path, "%s/sheet.png", harness_tmpdir());
	ASSERT_OK(calib_write_sheet(&l, path, err, sizeof err));
	_cleanup_raster_ raster_t sheet = { 0 };
	ASSERT_OK(load_photo(path, &sheet));
	EXPECT(sheet.width > l.width * 20 && sheet.height > l.height * 20);
	/* the fiducials are black, the bare margin white */
	double darkest = 1;
	for (size_t p = 0; p < sheet.width * sheet.height; p++)
		darkest = MIN(darkest, sheet.v[p]);
	EXPECT_LE(darkest, 0.01);
}

/* ---------------------------------------------------------------- measuring */

static void measure_synthetic(double (*truth)(double), const synth_camera_t *cam, bool auto_locate, calib_result_t *res,
			      calib_layout_t *l, int *ret)
{
	char err[512] = "";
	double corners[CALIB_FIDUCIALS][2];
	_cleanup_raster_ raster_t photo = { 0 };
	if ((*ret = small_layout(l, 2)) < 0 || (*ret = photograph(l, truth, cam, &photo, corners)) < 0)
		return;
	calib_measure_options_t o;
	options_from_camera(cam, &o);
	o.auto_locate = auto_locate;
	/* corners as a person clicks them: a pixel or two off */
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		o.corners[f][0] = corners[f][0] + (f % 2 ? 1.5 : -1.0);
		o.corners[f][1] = corners[f][1] + (f / 2 ? -1.0 : 1.5);
	}
	*ret = calib_measure(l, &photo, &o, res, err, sizeof err);
	if (*ret < 0)
		harness_fail(__FILE__, __LINE__, "calib_measure: %s", err);
}

TEST(measure_recovers_the_curve_from_given_corners)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	_cleanup_calib_result_ calib_result_t res = { 0 };
	int r;
	measure_synthetic(synth_truth_smooth, &cam, false, &res, &l, &r);
	ASSERT(r == 0);
	double rms = synth_curve_rms(&res, synth_truth_smooth);
	EXPECT_LE(rms, 0.01);
	EXPECT_LE(res.residual_mm, 0.05);
	/* the lens falloff was seen: it darkens towards the corners */
	EXPECT(res.vignette[0] < -0.05);

	/* the material file loads, carries the curve, and inverts back to the depths */
	char path[512], plot[512], err[512] = "";
	snprintf(path, sizeof path, "%s/testwood.material", harness_tmpdir());
	snprintf(plot, sizeof plot, "%s/fit.png", harness_tmpdir());
	material_t m;
	ASSERT_OK(calib_write_material(&l, &res, "testwood", path, &m, err, sizeof err));
	material_t again;
	ASSERT_OK(material_find(&again, path, err, sizeof err));
	EXPECT_STR_EQ(again.name, "testwood");
	EXPECT(!again.estimated);
	EXPECT_NEAR(again.cell_area, sqrt(3) / 2, 1e-5);
	EXPECT_INT_EQ(again.n_samples, 9);
	EXPECT(again.n_sprites >= 2);
	for (size_t d = 1; d < again.n_samples && again.depth[d] <= again.max_depth; d++) {
		bool clamped;
		double depth = material_depth_for(&again, synth_truth_smooth(again.depth[d]), &clamped);
		EXPECT_NEAR(depth, again.depth[d], 0.08);
	}
	struct stat st;
	EXPECT(stat(again.sprite_path[0], &st) == 0 && st.st_size > 0);
	ASSERT_OK(calib_write_plot(&res, plot, err, sizeof err));
	EXPECT(stat(plot, &st) == 0 && st.st_size > 1000);
}

TEST(measure_finds_the_fiducials_itself)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	cam.rotation_deg = -4;
	cam.offset[0] = 60;
	cam.offset[1] = 480;
	cam.perspective = -0.001;
	cam.seed = 11;
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	_cleanup_calib_result_ calib_result_t res = { 0 };
	int r;
	measure_synthetic(synth_truth_smooth, &cam, true, &res, &l, &r);
	ASSERT(r == 0);
	EXPECT_LE(synth_curve_rms(&res, synth_truth_smooth), 0.01);
	EXPECT_LE(res.residual_mm, 0.05);
}

TEST(measure_fixes_a_non_monotone_measurement)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	cam.seed = 5;
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	_cleanup_calib_result_ calib_result_t res = { 0 };
	int r;
	measure_synthetic(truth_bump, &cam, false, &res, &l, &r);
	ASSERT(r == 0);
	/* the bump is measured, and pooled away in the fit */
	EXPECT(res.mean[3] > res.mean[2]);
	for (size_t d = 1; d < res.n_depths; d++)
		EXPECT_LE(res.fit[d], res.fit[d - 1]);
	EXPECT_NEAR(res.fit[2], res.fit[3], 1e-12);
	char path[512], err[512] = "";
	snprintf(path, sizeof path, "%s/bump.material", harness_tmpdir());
	EXPECT_OK(calib_write_material(&l, &res, "bump", path, NULL, err, sizeof err));
}

TEST(measure_refuses_a_photo_of_another_layout)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	_cleanup_calib_layout_ calib_layout_t l = { 0 }, other = { 0 };
	ASSERT_OK(small_layout(&l, 2));
	ASSERT_OK(small_layout(&other, 3));
	char err[512] = "";
	double corners[CALIB_FIDUCIALS][2];
	_cleanup_raster_ raster_t photo = { 0 };
	ASSERT_OK(photograph(&l, synth_truth_smooth, &cam, &photo, corners));
	calib_measure_options_t o;
	options_from_camera(&cam, &o);
	_cleanup_calib_result_ calib_result_t res = { 0 };

	/* the right corners, but the layout of a pattern with three rows a depth */
	memcpy(o.corners, corners, sizeof corners);
	int r = calib_measure(&other, &photo, &o, &res, err, sizeof err);
	EXPECT_MSG(r == -EDOM, "r = %d: %s (residual %g)", r, err, res.residual_mm);
	EXPECT_MSG(strstr(err, "layout") != NULL, "message: %s", err);
	/* corners in the right cyclic order, but starting at the wrong fiducial */
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++)
		memcpy(o.corners[f], corners[(f + 1) % CALIB_FIDUCIALS], sizeof o.corners[f]);
	r = calib_measure(&l, &photo, &o, &res, err, sizeof err);
	EXPECT_MSG(r == -EINVAL && strstr(err, "large fiducial (two rings) is at the corner given upper-left"), "r = %d: %s",
		   r, err);
	/* three corners in a line */
	memcpy(o.corners, corners, sizeof corners);
	o.corners[1][0] = (o.corners[0][0] + o.corners[2][0]) / 2;
	o.corners[1][1] = (o.corners[0][1] + o.corners[2][1]) / 2;
	r = calib_measure(&l, &photo, &o, &res, err, sizeof err);
	EXPECT_MSG(r == -EDOM, "r = %d: %s", r, err);
	/* a pattern that would reach outside the photo */
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++)
		o.corners[f][0] = corners[f][0] + 300;
	r = calib_measure(&l, &photo, &o, &res, err, sizeof err);
	EXPECT_MSG(r == -EDOM && strstr(err, "outside the photo"), "r = %d: %s", r, err);
	/* auto: a photo of nothing has no fiducials */
	_cleanup_free_ float *flat = malloc(300 * 300 * sizeof *flat);
	ASSERT(flat);
	for (size_t p = 0; p < 300 * 300; p++)
		flat[p] = 0.4f + 0.1f * (float)((p * 7919) % 13) / 13;
	raster_t blank = { 300, 300, flat, 0, 300, 1, 1 };
	o.auto_locate = true;
	o.reference[0] = o.reference[1] = 10;
	r = calib_measure(&l, &blank, &o, &res, err, sizeof err);
	EXPECT_MSG(r == -ENOENT && strstr(err, "fiducials"), "r = %d: %s", r, err);
}

/* Measures a photo of a small pattern taken by `cam`, from the true corners
 * (-1000, and err says so, if the photo cannot be made). */
static int measure_with_camera(const synth_camera_t *cam, char *err, size_t errsz)
{
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	double corners[CALIB_FIDUCIALS][2];
	_cleanup_raster_ raster_t photo = { 0 };
	if (small_layout(&l, 2) < 0 || photograph(&l, synth_truth_smooth, cam, &photo, corners) < 0)
		return snprintf(err, errsz, "cannot make the photo"), -1000;
	calib_measure_options_t o;
	options_from_camera(cam, &o);
	memcpy(o.corners, corners, sizeof corners);
	_cleanup_calib_result_ calib_result_t res = { 0 };
	return calib_measure(&l, &photo, &o, &res, err, errsz);
}

TEST(measure_refuses_a_saturated_reference)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	cam.gain = 1.35; /* 0.8 x 1.35 clips */
	char err[512] = "";
	int r = measure_with_camera(&cam, err, sizeof err);
	EXPECT_MSG(r == -ERANGE && strstr(err, "reference patch is saturated"), "r = %d: %s", r, err);
}

/* The plate clipped white while the (darker) reference is fine: the top of
 * the curve would be flat, so the measurement is refused. */
TEST(measure_refuses_a_saturated_bare_surface)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	cam.reference_albedo = 0.2;
	cam.gain = 2.6; /* bare 0.5 x 2.6 clips; the reference's 0.2 x 2.6 does not */
	char err[512] = "";
	int r = measure_with_camera(&cam, err, sizeof err);
	EXPECT_MSG(r == -ERANGE && strstr(err, "bare surface is saturated"), "r = %d: %s", r, err);
}

/* ---------------------------------------------------------------- photos that prove nothing */

/* `cam`'s photo of the small layout, decoded with its per-channel clipping
 * like `calibrate measure` does, measured from the true corners (or the
 * given ones, or auto); the result code, the message in err. */
static int measure_bad_photo(const synth_camera_t *cam, const double (*given)[2], bool auto_locate, char *err,
			     size_t errsz)
{
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	double corners[CALIB_FIDUCIALS][2];
	char path[512];
	snprintf(path, sizeof path, "%s/bad.png", harness_tmpdir());
	if (small_layout(&l, 2) < 0 || synth_photo(&l, synth_truth_smooth, cam, path, corners) < 0)
		return snprintf(err, errsz, "cannot make the photo"), -1000;
	_cleanup_raster_ raster_t photo = { 0 }, clipped = { 0 };
	image_source_t src = { .path = path, .fd = -1 };
	if (image_load_luminance_clipped(&src, NULL, &photo, &clipped, NULL, err, errsz) < 0)
		return -1001;
	calib_measure_options_t o;
	options_from_camera(cam, &o);
	o.clipped = &clipped;
	o.auto_locate = auto_locate;
	memcpy(o.corners, given ? given : (const double(*)[2])corners, sizeof o.corners);
	_cleanup_calib_result_ calib_result_t res = { 0 };
	return calib_measure(&l, &photo, &o, &res, err, errsz);
}

TEST(measure_refuses_noise_with_hand_corners)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	cam.scene = SYNTH_NOISE;
	char err[512] = "";
	int r = measure_bad_photo(&cam, NULL, false, err, sizeof err);
	EXPECT_MSG(r == -EDOM && strstr(err, "deepest pits and fiducial pits show darker than the bare surface"),
		   "r = %d: %s", r, err);
	cam.falloff = 0; /* a flat photo of noise, as --vignette none would take it */
	r = measure_bad_photo(&cam, NULL, false, err, sizeof err);
	EXPECT_MSG(r == -EDOM && strstr(err, "show darker"), "flat: r = %d: %s", r, err);
}

TEST(measure_refuses_blotches)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	cam.scene = SYNTH_BLOBS;
	char err[512] = "";
	int r = measure_bad_photo(&cam, NULL, true, err, sizeof err);
	EXPECT_MSG(r == -EDOM || r == -ENOENT || r == -EINVAL, "auto: r = %d: %s", r, err);
	r = measure_bad_photo(&cam, NULL, false, err, sizeof err);
	EXPECT_MSG(r == -EDOM, "hand corners: r = %d: %s", r, err);
}

TEST(measure_refuses_crossed_and_mirrored_corners)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	double c[CALIB_FIDUCIALS][2];
	char path[512], err[512] = "";
	snprintf(path, sizeof path, "%s/corners.png", harness_tmpdir());
	ASSERT_OK(small_layout(&l, 2));
	ASSERT_OK(synth_photo(&l, synth_truth_smooth, &cam, path, c));
	/* lower-right and upper-right swapped: the edges cross */
	double crossed[CALIB_FIDUCIALS][2] = { { c[0][0], c[0][1] }, { c[2][0], c[2][1] }, { c[1][0], c[1][1] },
					       { c[3][0], c[3][1] } };
	int r = measure_bad_photo(&cam, (const double(*)[2])crossed, false, err, sizeof err);
	EXPECT_MSG(r == -EINVAL && strstr(err, "the corners cross"), "r = %d: %s", r, err);
	/* round the other way */
	double mirrored[CALIB_FIDUCIALS][2] = { { c[0][0], c[0][1] }, { c[3][0], c[3][1] }, { c[2][0], c[2][1] },
						{ c[1][0], c[1][1] } };
	r = measure_bad_photo(&cam, (const double(*)[2])mirrored, false, err, sizeof err);
	EXPECT_MSG(r == -EINVAL && strstr(err, "the wrong way"), "r = %d: %s", r, err);
	/* rotated 180 degrees: the right turn, the wrong start */
	double rotated[CALIB_FIDUCIALS][2] = { { c[2][0], c[2][1] }, { c[3][0], c[3][1] }, { c[0][0], c[0][1] },
					       { c[1][0], c[1][1] } };
	r = measure_bad_photo(&cam, (const double(*)[2])rotated, false, err, sizeof err);
	EXPECT_MSG(r == -EINVAL && strstr(err, "large fiducial (two rings) is at the corner given upper-right"), "r = %d: %s",
		   r, err);
}

TEST(measure_refuses_clipping_in_one_channel)
{
	/* warm light: red and green clip on the bare wood, blue and the luminance do not */
	synth_camera_t cam;
	synth_camera_init(&cam);
	cam.reference_albedo = 0.3;
	cam.tint[0] = 2.4, cam.tint[1] = 2.1, cam.tint[2] = 0.5;
	char err[512] = "";
	int r = measure_bad_photo(&cam, NULL, false, err, sizeof err);
	EXPECT_MSG(r == -ERANGE && strstr(err, "bare surface is saturated") && strstr(err, "colour channel"), "r = %d: %s",
		   r, err);
}

TEST(measure_refuses_a_covered_or_dark_reference)
{
	synth_camera_t cam;
	synth_camera_init(&cam);
	char err[512] = "";
	/* a third of the box under a dark cloth */
	memcpy(cam.cover, (double[4]){ cam.reference[0], cam.reference[1], cam.reference[2] / 3, cam.reference[3] },
	       sizeof cam.cover);
	cam.cover_albedo = 0.035;
	int r = measure_bad_photo(&cam, NULL, false, err, sizeof err);
	EXPECT_MSG(r == -ERANGE && strstr(err, "reference patch is not uniform"), "partly: r = %d: %s", r, err);
	/* all of it: the cloth is taken for the reference */
	cam.cover[2] = cam.reference[2];
	r = measure_bad_photo(&cam, NULL, false, err, sizeof err);
	EXPECT_MSG(r == -ERANGE && strstr(err, "reference patch is dark"), "fully: r = %d: %s", r, err);
	/* a grey card that reads darker than its stated albedo allows */
	memset(cam.cover, 0, sizeof cam.cover);
	cam.reference_albedo = 0.12;
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	double corners[CALIB_FIDUCIALS][2];
	_cleanup_raster_ raster_t photo = { 0 };
	ASSERT_OK(small_layout(&l, 2));
	ASSERT_OK(photograph(&l, synth_truth_smooth, &cam, &photo, corners));
	calib_measure_options_t o;
	options_from_camera(&cam, &o);
	o.reference_albedo = 0.8; /* claimed; the card is 0.12 */
	memcpy(o.corners, corners, sizeof corners);
	_cleanup_calib_result_ calib_result_t res = { 0 };
	r = calib_measure(&l, &photo, &o, &res, err, sizeof err);
	EXPECT_MSG(r == -ERANGE && strstr(err, "brighter than white") && strstr(err, "--reference-albedo 0.8"), "r = %d: %s",
		   r, err);
}

TEST(measure_refuses_a_photo_far_too_small)
{
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	ASSERT_OK(small_layout(&l, 2));
	static float v[32 * 32];
	for (size_t p = 0; p < ARRAY_SIZE(v); p++)
		v[p] = 0.4f;
	raster_t tiny = { 32, 32, v, 0, 32, 1, 1 };
	calib_measure_options_t o = { .auto_locate = true, .reference = { 1, 1, 4, 4 }, .reference_albedo = 0.8 };
	_cleanup_calib_result_ calib_result_t res = { 0 };
	char err[512] = "";
	int r = calib_measure(&l, &tiny, &o, &res, err, sizeof err);
	EXPECT_MSG(r == -EDOM && strstr(err, "far too small") && strstr(err, "at least 5 px/mm"), "r = %d: %s", r, err);
}

/* ---------------------------------------------------------------- the command line and rs274 */

/* Runs argv in `dir` (also its HOME), output into dir/LOG; the exit
 * status, or -1 if it did not exit normally within RUN_TIMEOUT_S. */
static int run_in(const char *dir, const char *log, char *const argv[])
{
	pid_t pid = fork();
	if (pid < 0)
		return -1;
	if (pid == 0) {
		char path[1024];
		snprintf(path, sizeof path, "%s/%s", dir, log);
		int in = open("/dev/null", O_RDONLY), out = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
		if (in < 0 || out < 0 || chdir(dir) < 0 || dup2(in, 0) < 0 || dup2(out, 1) < 0 || dup2(out, 2) < 0)
			_exit(127);
		setenv("HOME", dir, 1);
		execv(argv[0], argv);
		_exit(127);
	}
	for (int waited_ms = 0;; waited_ms += 10) {
		int status;
		pid_t r = waitpid(pid, &status, WNOHANG);
		if (r == pid)
			return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
		if (r < 0 || waited_ms > RUN_TIMEOUT_S * 1000) {
			kill(pid, SIGKILL);
			waitpid(pid, &status, 0);
			return -1;
		}
		nanosleep(&(struct timespec){ 0, 10 * 1000 * 1000 }, NULL);
	}
}

static bool file_contains(const char *dir, const char *file, const char *needle)
{
	char path[1024];
	snprintf(path, sizeof path, "%s/%s", dir, file);
	FILE *f = fopen(path, "r");
	if (!f)
		return false;
	char line[2048];
	bool found = false;
	while (!found && fgets(line, sizeof line, f))
		found = strstr(line, needle) != NULL;
	fclose(f);
	return found;
}

TEST(cli_pattern_then_measure)
{
	const char *dir = harness_tmpdir();
	char relative[1024], pitmill[PATH_MAX];
	snprintf(relative, sizeof relative, "%s/pitmill", harness_build_dir());
	if (!realpath(relative, pitmill) || access(pitmill, X_OK) != 0)
		SKIP("build/pitmill is not built");
	char *pattern[] = { pitmill, "calibrate", "pattern", "--material", "oak", "--depths", "0:2:0.25",
			    "--rows-per-depth", "2", "--pits-per-row", "10", "--spindle-rpm", "9000", "--dialect", "linuxcnc",
			    "-o", "prog.ngc", "--layout", "layout.json", "--sheet", "sheet.png", NULL };
	ASSERT(run_in(dir, "pattern.log", pattern) == 0);

	/* LinuxCNC's interpreter runs the program and feeds to every pit once, at a pattern depth */
	if (access(RS274, X_OK) == 0) {
		char *rs274[] = { RS274, "-g", "-v", "rs274ngc.var", "prog.ngc", "out.canon", NULL };
		EXPECT(run_in(dir, "rs274.log", rs274) == 0);
		char path[1024], line[512];
		snprintf(path, sizeof path, "%s/out.canon", dir);
		FILE *f = fopen(path, "r");
		ASSERT(f);
		size_t plunges = 0;
		while (fgets(line, sizeof line, f)) {
			const char *call = strstr(line, "STRAIGHT_FEED(");
			double x, y, z;
			if (!call || sscanf(call + 14, "%lf, %lf, %lf", &x, &y, &z) != 3 || z >= 0)
				continue;
			plunges++;
			EXPECT_MSG(fabs(z * 4 - round(z * 4)) < 1e-3 && z >= -2 - 1e-3, "plunge to %g", z);
		}
		fclose(f);
		EXPECT_INT_EQ(plunges, 8 * 2 * 10 + 3 * 7 + 19);
	}

	/* the layout the command wrote, photographed */
	char path[1024], err[512];
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	snprintf(path, sizeof path, "%s/layout.json", dir);
	ASSERT_OK(calib_layout_load(&l, path, err, sizeof err));
	synth_camera_t cam;
	synth_camera_init(&cam);
	double corners[CALIB_FIDUCIALS][2];
	snprintf(path, sizeof path, "%s/photo.png", dir);
	ASSERT_OK(synth_photo(&l, synth_truth_smooth, &cam, path, corners));
	char reference[64];
	snprintf(reference, sizeof reference, "%g,%g,%g,%g", cam.reference[0], cam.reference[1], cam.reference[2],
		 cam.reference[3]);
	char *measure[] = { pitmill, "calibrate", "measure", "photo.png", "--layout", "layout.json", "--corners", "auto",
			    "--reference", reference, "--reference-albedo", "0.8", "-o", "oak.material", "--plot", "fit.png",
			    NULL };
	EXPECT(run_in(dir, "measure.log", measure) == 0);
	material_t m;
	snprintf(path, sizeof path, "%s/oak.material", dir);
	ASSERT_OK(material_load(&m, path, err, sizeof err));
	EXPECT_STR_EQ(m.name, "oak");
	EXPECT_NEAR(m.albedo[0], synth_truth_smooth(0), 0.015);

	/* bad options: exit 2, naming the option and what is allowed */
	char *bad_depths[] = { pitmill, "calibrate", "pattern", "--material", "oak", "--depths", "0.5:2:0.25", "-o", "x.nc",
			       "--layout", "x.json", NULL };
	EXPECT_INT_EQ(run_in(dir, "bad.log", bad_depths), 2);
	EXPECT(file_contains(dir, "bad.log", "--depths '0.5:2:0.25'"));
	char *bad_dialect[] = { pitmill, "calibrate", "pattern", "--material", "oak", "--depths", "0:2:0.25",
				"--dialect", "fanuc", "-o", "x.nc", "--layout", "x.json", NULL };
	EXPECT_INT_EQ(run_in(dir, "bad.log", bad_dialect), 2);
	EXPECT(file_contains(dir, "bad.log", "allowed grbl, linuxcnc, mach3"));
	char *bad_corners[] = { pitmill, "calibrate", "measure", "photo.png", "--layout", "layout.json", "--corners",
				"1,2,3", "--reference", reference, "--reference-albedo", "0.8", "-o", "y.material", NULL };
	EXPECT_INT_EQ(run_in(dir, "bad.log", bad_corners), 2);
	EXPECT(file_contains(dir, "bad.log", "--corners '1,2,3'"));
	char *bad_albedo[] = { pitmill, "calibrate", "measure", "photo.png", "--layout", "layout.json", "--corners", "auto",
			       "--reference", reference, "--reference-albedo", "1.5", "-o", "y.material", NULL };
	EXPECT_INT_EQ(run_in(dir, "bad.log", bad_albedo), 2);
	EXPECT(file_contains(dir, "bad.log", "--reference-albedo '1.5'"));

	/* a reference off the photo, and a layout that is not this plate's: exit 1 */
	char *off_photo[] = { pitmill, "calibrate", "measure", "photo.png", "--layout", "layout.json", "--corners", "auto",
			      "--reference", "450,500,50,50", "--reference-albedo", "0.8", "-o", "y.material", NULL };
	EXPECT_INT_EQ(run_in(dir, "bad.log", off_photo), 1);
	EXPECT(file_contains(dir, "bad.log", "not inside"));
	char *other[] = { pitmill, "calibrate", "pattern", "--material", "oak", "--depths", "0:2:0.5", "--spindle-rpm",
			  "9000", "-o", "other.nc", "--layout", "other.json", NULL };
	ASSERT(run_in(dir, "other.log", other) == 0);
	char *mismatch[] = { pitmill, "calibrate", "measure", "photo.png", "--layout", "other.json", "--corners", "auto",
			     "--reference", reference, "--reference-albedo", "0.8", "-o", "y.material", NULL };
	EXPECT_INT_EQ(run_in(dir, "bad.log", mismatch), 1);
	EXPECT(file_contains(dir, "bad.log", "photo.png: "));

	/* a refused photo leaves the material and its sprites as they were */
	_cleanup_free_ char *before = NULL, *sprite_before = NULL, *after = NULL, *sprite_after = NULL;
	size_t n_before = 0, n_sprite = 0, n_after = 0, n_sprite_after = 0;
	char sprite[1024];
	snprintf(path, sizeof path, "%s/oak.material", dir);
	snprintf(sprite, sizeof sprite, "%s/oak.sprite-0.png", dir);
	ASSERT_OK(read_file_full(path, 1 << 20, &before, &n_before));
	ASSERT_OK(read_file_full(sprite, 1 << 20, &sprite_before, &n_sprite));
	synth_camera_t noisy = cam;
	noisy.scene = SYNTH_NOISE;
	char noise_path[1100], hand[256];
	snprintf(noise_path, sizeof noise_path, "%s/noise.png", dir);
	ASSERT_OK(synth_photo(&l, synth_truth_smooth, &noisy, noise_path, corners));
	snprintf(hand, sizeof hand, "%.1f,%.1f,%.1f,%.1f,%.1f,%.1f,%.1f,%.1f", corners[0][0], corners[0][1], corners[1][0],
		 corners[1][1], corners[2][0], corners[2][1], corners[3][0], corners[3][1]);
	char *noise[] = { pitmill, "calibrate", "measure", "noise.png", "--layout", "layout.json", "--corners", hand,
			  "--reference", reference, "--reference-albedo", "0.8", "-o", "oak.material", "--plot", "fit.png",
			  NULL };
	EXPECT_INT_EQ(run_in(dir, "noise.log", noise), 1);
	EXPECT(file_contains(dir, "noise.log", "pitmill calibrate: noise.png: "));
	ASSERT_OK(read_file_full(path, 1 << 20, &after, &n_after));
	ASSERT_OK(read_file_full(sprite, 1 << 20, &sprite_after, &n_sprite_after));
	EXPECT(n_after == n_before && !memcmp(after, before, n_before));
	EXPECT(n_sprite_after == n_sprite && !memcmp(sprite_after, sprite_before, n_sprite));

	/* a plot that cannot be written: refused before anything is */
	char *no_plot[] = { pitmill, "calibrate", "measure", "photo.png", "--layout", "layout.json", "--corners", "auto",
			    "--reference", reference, "--reference-albedo", "0.8", "-o", "birch.material", "--plot",
			    "/nonexistent/fit.png", NULL };
	EXPECT_INT_EQ(run_in(dir, "noplot.log", no_plot), 1);
	EXPECT(file_contains(dir, "noplot.log", "/nonexistent/fit.png: its folder /nonexistent does not exist"));
	snprintf(path, sizeof path, "%s/birch.material", dir);
	snprintf(sprite, sizeof sprite, "%s/birch.sprite-0.png", dir);
	EXPECT(access(path, F_OK) != 0 && access(sprite, F_OK) != 0);
}
