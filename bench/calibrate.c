/*
 * bench/calibrate.c — `pitmill calibrate measure` on a camera-sized photo:
 * the wall and CPU time of each stage and the accuracy of the curve.
 *
 * The default pattern (0:2.5:0.25 mm, 3 rows of 12 pits a depth, 0.8 mm
 * pits at 1 mm pitch: a 34 x 48 mm plate) is photographed synthetically
 * (tests/calib_synth.h) by a 12 Mpixel camera at about 55 pixels per mm,
 * 2 degrees off square with perspective, cos^4 vignetting and noise. The
 * photo is decoded, measured with given corners and with `auto`, and the
 * material written; each step's time and the RMS error of the recovered
 * curve against the truth are printed. Then the same camera's bad photos
 * (noise, blotches, red and green clipped, a third of the reference
 * covered, crossed corners) are measured, each refusal timed: the goal is
 * a refusal within 2 s.
 *
 *   build/bench/calibrate [WIDTHxHEIGHT]
 */
#include "tests/calib_synth.h"

#include <stdio.h>
#include <time.h>
#include <unistd.h>

static double clock_s(clockid_t id)
{
	struct timespec ts;
	clock_gettime(id, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

typedef struct stopwatch {
	double wall, cpu;
} stopwatch_t;

static stopwatch_t start(void)
{
	return (stopwatch_t){ clock_s(CLOCK_MONOTONIC), clock_s(CLOCK_PROCESS_CPUTIME_ID) };
}

static void report(const char *what, stopwatch_t t)
{
	printf("%-34s %7.2f s wall %7.2f s CPU\n", what, clock_s(CLOCK_MONOTONIC) - t.wall,
	       clock_s(CLOCK_PROCESS_CPUTIME_ID) - t.cpu);
}

/* Each bad photo of `good`'s camera, decoded and measured as `calibrate
 * measure` does: the time to the refusal, and the refusal's first words. */
static void refusals(const calib_layout_t *l, const synth_camera_t *good, const char *path)
{
	static const char *const names[] = { "noise", "blotches", "red+green clipped", "reference 1/3 covered",
					     "crossed corners" };
	for (size_t k = 0; k < ARRAY_SIZE(names); k++) {
		synth_camera_t cam = *good;
		double c[CALIB_FIDUCIALS][2];
		cam.scene = k == 0 ? SYNTH_NOISE : k == 1 ? SYNTH_BLOBS : SYNTH_PATTERN;
		if (k == 2) {
			cam.reference_albedo = 0.3;
			cam.tint[0] = 2.4, cam.tint[1] = 2.1, cam.tint[2] = 0.5;
		}
		if (k == 3) {
			memcpy(cam.cover, cam.reference, sizeof cam.cover);
			cam.cover[2] /= 3;
			cam.cover_albedo = 0.035;
		}
		if (synth_photo(l, synth_truth_smooth, &cam, path, c) < 0)
			return (void)fprintf(stderr, "cannot synthesise the %s photo\n", names[k]);
		if (k == 4)
			for (int a = 0; a < 2; a++) {
				double t = c[1][a];
				c[1][a] = c[2][a], c[2][a] = t;
			}
		char err[1024] = "";
		_cleanup_raster_ raster_t photo = { 0 }, clipped = { 0 };
		image_source_t src = { .path = path, .fd = -1 };
		calib_measure_options_t o = { .reference_albedo = cam.reference_albedo, .vignette = CALIB_VIGNETTE_RADIAL,
					      .clipped = &clipped };
		memcpy(o.reference, cam.reference, sizeof o.reference);
		memcpy(o.corners, c, sizeof o.corners);
		_cleanup_calib_result_ calib_result_t res = { 0 };
		stopwatch_t t = start();
		int r = image_load_luminance_clipped(&src, NULL, &photo, &clipped, NULL, err, sizeof err);
		if (r >= 0)
			r = calib_measure(l, &photo, &o, &res, err, sizeof err);
		char what[64];
		snprintf(what, sizeof what, "refuse: %s", names[k]);
		report(what, t);
		printf("    %s: %.70s%s\n", r < 0 ? "refused" : "ACCEPTED", err, strlen(err) > 70 ? "..." : "");
	}
}

int main(int argc, char **argv)
{
	size_t w = 4000, h = 3000;
	if (argc > 1 && sscanf(argv[1], "%zux%zu", &w, &h) != 2)
		return fprintf(stderr, "usage: %s [WIDTHxHEIGHT]\n", argv[0]), 2;
	char err[1024], dir[] = "/tmp/pitmill-bench-calibrate-XXXXXX", photo_path[128], material[128];
	_cleanup_calib_layout_ calib_layout_t l = { 0 };
	if (synth_layout(&l, 11, 3, 12) < 0 || !mkdtemp(dir))
		return fprintf(stderr, "cannot set up in %s\n", dir), 1;
	snprintf(photo_path, sizeof photo_path, "%s/photo.png", dir);
	snprintf(material, sizeof material, "%s/bench.material", dir);

	synth_camera_t cam;
	synth_camera_init(&cam);
	double s = 0.88 * (double)h / l.height;
	cam.width = w;
	cam.height = h;
	cam.px_per_mm = s;
	cam.rotation_deg = 2;
	cam.perspective = 0.0015 / s * 10;
	cam.offset[0] = 0.1 * (double)w;
	cam.offset[1] = 0.95 * (double)h;
	double ref = 0.08 * (double)h;
	double reference[4] = { 0.1 * (double)w + (l.width + 6) * s, 0.4 * (double)h, ref, ref };
	memcpy(cam.reference, reference, sizeof reference);
	double corners[CALIB_FIDUCIALS][2];
	printf("photo %zu x %zu, %.1f px/mm, pattern %zu cells + 4 fiducials on %.1f x %.1f mm\n", w, h, s, l.n_pits,
	       l.width, l.height);
	stopwatch_t t = start();
	if (synth_photo(&l, synth_truth_smooth, &cam, photo_path, corners) < 0)
		return fprintf(stderr, "cannot synthesise the photo\n"), 1;
	report("synthesise (not pitmill)", t);

	_cleanup_raster_ raster_t photo = { 0 };
	image_source_t src = { .path = photo_path, .fd = -1 };
	t = start();
	if (image_load_luminance(&src, NULL, &photo, NULL, err, sizeof err) < 0)
		return fprintf(stderr, "%s\n", err), 1;
	report("decode the PNG", t);

	calib_measure_options_t o = { .reference_albedo = cam.reference_albedo, .vignette = CALIB_VIGNETTE_RADIAL };
	memcpy(o.reference, reference, sizeof reference);
	memcpy(o.corners, corners, sizeof corners);
	for (int auto_locate = 0; auto_locate < 2; auto_locate++) {
		_cleanup_calib_result_ calib_result_t res = { 0 };
		o.auto_locate = auto_locate;
		t = start();
		if (calib_measure(&l, &photo, &o, &res, err, sizeof err) < 0)
			return fprintf(stderr, "measure: %s\n", err), 1;
		report(auto_locate ? "measure, --corners auto" : "measure, corners given", t);
		printf("    curve RMS error %.4f albedo, pits placed within %.4f mm RMS\n", synth_curve_rms(&res, synth_truth_smooth), res.residual_mm);
		if (auto_locate) {
			t = start();
			if (calib_write_material(&l, &res, "bench", material, NULL, err, sizeof err) < 0)
				return fprintf(stderr, "%s\n", err), 1;
			report("write material + sprites", t);
		}
	}
	refusals(&l, &cam, photo_path);
	for (size_t k = 0; k < MATERIAL_MAX_SPRITES; k++) {
		char sprite[160];
		snprintf(sprite, sizeof sprite, "%s/bench.sprite-%zu.png", dir, k);
		unlink(sprite);
	}
	unlink(material);
	unlink(photo_path);
	rmdir(dir);
	return 0;
}
