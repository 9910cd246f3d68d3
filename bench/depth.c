/*
 * bench/depth.c — the depth fit against the paper's cell means, at 10,000
 * pits: eye-filtered error at sigma = 0.5 and 1 pitch, SSIM, and the wall
 * time of each.
 *
 * The example image (examples/images/landscape.png) is planned on a
 * 130 x 130 mm wood plate with 10,000 pits placed by ccpd (lambda 4, 20
 * Lloyd steps) and by hex; on the very same pits the albedos are chosen by
 * cell-mean and by fit (eye sigma 0.5 pitch, and 1 pitch), and the
 * metrics of planner/metrics.h are printed with the wall and CPU time of
 * each finish (the machine is shared: CPU time is the figure that does not
 * depend on the neighbours). Goal (issue 3): fit <= 0.6 x the cell-mean
 * eye-filtered RMSE at sigma = 0.5 pitch, in <= 2 s.
 *
 *   build/bench/depth [IMAGE]
 */
#include "planner/planner.h"

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double clock_s(clockid_t id)
{
	struct timespec ts;
	clock_gettime(id, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
static double now(void) { return clock_s(CLOCK_MONOTONIC); }
static double cpu(void) { return clock_s(CLOCK_PROCESS_CPUTIME_ID); }

static int run(const char *image, place_method_t method)
{
	planner_options_t o;
	planner_options_init(&o);
	o.material = "etc/materials/wood.material";
	o.n_pits = 10000;
	o.method = method;
	o.iterations = 20;
	char err[1024];
	image_source_t src = { .path = image, .fd = -1 };
	planner_target_t t;
	place_result_t placed = { 0 };
	double t0 = now();
	if (planner_prepare(&o, &src, NULL, &t, err, sizeof err) < 0 || planner_place(&o, &t, NULL, &placed, err, sizeof err) < 0) {
		fprintf(stderr, "bench/depth: %s\n", err);
		return 1;
	}
	printf("%s, %zu pits, working raster %zu x %zu (%.3f mm pixels, pitch %.3f mm), prepare + place %.2f s\n",
	       place_method_name(method), placed.n, t.target.width, t.target.height, t.target.sx, t.pitch, now() - t0);
	printf("  %-22s %8s %8s %8s %8s %8s %6s %8s %8s\n", "depth", "rmse", "eye0.5", "eye1", "ssim0.5", "ssim1", "iter",
	       "wall s", "cpu s");
	const struct { const char *name; depth_method_t depth; double sigma; } runs[] = {
		{ "cell-mean", DEPTH_CELL_MEAN, 0.5 },
		{ "fit (sigma 0.5 pitch)", DEPTH_FIT, 0.5 },
		{ "fit (sigma 1 pitch)", DEPTH_FIT, 1.0 },
	};
	double base = 0, base_wall = 0, base_cpu = 0;
	for (size_t i = 0; i < sizeof runs / sizeof runs[0]; i++) {
		plan_t plan;
		metrics_t m;
		o.view_sigma = runs[i].sigma;
		t0 = now();
		double c0 = cpu();
		if (planner_finish(&o, &t, &placed, runs[i].depth, NULL, &plan, &m, err, sizeof err) < 0) {
			fprintf(stderr, "bench/depth: %s\n", err);
			return 1;
		}
		double dt = now() - t0, dc = cpu() - c0;
		if (i == 0) {
			base = m.rmse_eye_half;
			base_wall = dt;
			base_cpu = dc;
		}
		printf("  %-22s %8.5f %8.5f %8.5f %8.4f %8.4f %6d %8.2f %8.2f   eye0.5 = %.2f x cell-mean\n", runs[i].name,
		       m.rmse, m.rmse_eye_half, m.rmse_eye_one, m.ssim_eye_half, m.ssim_eye_one, m.fit_iterations, dt, dc,
		       m.rmse_eye_half / base);
		plan_free(&plan);
	}
	printf("  (a finish with cell-mean depths, %.2f s wall / %.2f s CPU, is coverage, depths and metrics;\n"
	       "   what a fit row costs beyond it is the fit itself)\n", base_wall, base_cpu);
	place_result_free(&placed);
	planner_target_free(&t);
	return 0;
}

int main(int argc, char **argv)
{
	const char *image = argc > 1 ? argv[1] : "examples/images/landscape.png";
	return run(image, PLACE_CCPD) || run(image, PLACE_HEX);
}
