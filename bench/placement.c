/*
 * bench/placement.c — placement figures: wall time, capacity error, δ_X,
 * repairs and peak memory, for 10,000 and 100,000 pits, uniform (λ = 0)
 * and image-driven (λ = 4 on a synthetic image), ccpd against the paper's
 * method (its iterations capped, since it never converges); and on photos,
 * how irregular the layout is and how far λ moves pits off edges.
 *
 *   build/bench/placement [-m ccpd|paper] [-l LAMBDA] [-i STEPS] [N ...]
 *   build/bench/placement -p|-s [-m ccpd|paper] [-l LAMBDA] [-i STEPS] N IMAGE ...
 *   build/bench/placement -H N IMAGE ...
 *   build/bench/placement -f DIR N IMAGE
 *
 * default: both methods, λ = 0 and 4, N = 10000 and 100000; -m and -l
 * narrow the cases to one method or one λ (for profiling one case), -i
 * sets the Lloyd steps (default: the method's own, paper capped).
 *
 * -p plans each IMAGE as `pitmill plan` would (130 x 130 mm wood, 5 mm
 * margin, N pits, seed 3) at λ = 0 and at the default λ (or -l), λ in
 * units of the image's mean E as the planner counts it, and prints ψ6
 * (local and global, pits 2 pitches inside: planner/place/pattern.h), the
 * border band's nearest-neighbour distance over the interior's, and mean
 * E at the pits with its ratio to λ = 0; -s prints the radially averaged
 * spectrum of the positions instead of the ratio. -H prints E's
 * histogram at pit scale. -f draws docs/figures' placement-spectrum.png
 * and lambda-scale.png from IMAGE.
 *
 * Each case runs in its own child process so that its peak RSS and CPU
 * time (getrusage of the child) are its own; CPU time is printed beside
 * the wall time because the machine is shared, and wall time alone then
 * says more about the neighbours than about the placement. The synthetic
 * image's error map is computed before either clock starts; mean_E (E at
 * the pit centres) is reported for λ = 0 too, as the baseline. The plate is sized so that the pits' mean
 * spacing is 1.3 x (diameter + wall), as a typical plan would be. The
 * synthetic image is a field of bright discs on a dark ground; E is its
 * eq. 3–4 standard deviation over the pit's disc, computed directly. Its
 * λ is in raw E units (place_pits() itself does not rescale).
 */
#include "planner/place/pattern.h"
#include "planner/place/placement.h"
#include "planner/image/canvas.h"
#include "planner/planner.h"
#include "common/macro.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

static const double DIAMETER = 0.8, WALL = 0.2, MARGIN = 1;

static double now(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

/* CPU seconds of the whole process, every thread. */
static double cpu_seconds(void)
{
	struct rusage ru;
	getrusage(RUSAGE_SELF, &ru);
	return (double)ru.ru_utime.tv_sec + (double)ru.ru_utime.tv_usec * 1e-6 + (double)ru.ru_stime.tv_sec +
	       (double)ru.ru_stime.tv_usec * 1e-6;
}

static double plate_side(size_t n)
{
	const double pitch = 1.3 * (DIAMETER + WALL);
	return sqrt((double)n * sqrt(3.0) / 2) * pitch + 2 * MARGIN;
}

/* Bright discs of radius 0.06 side on a 5x5 lattice, jittered; E over a
 * disc of the pit's radius. Pixels: 0.25 mm. */
static int synthetic_error_map(double side, raster_t *e)
{
	const size_t w = (size_t)(side / 0.25);
	_cleanup_free_ float *img = malloc(w * w * sizeof *img);
	if (!img || raster_alloc(e, w, w) < 0)
		return -ENOMEM;
	e->x0 = 0;
	e->y1 = side;
	e->sx = e->sy = side / (double)w;
	for (size_t j = 0; j < w; j++)
		for (size_t i = 0; i < w; i++) {
			double x = ((double)i + 0.5) * e->sx, y = side - ((double)j + 0.5) * e->sy, v = 0;
			for (int k = 0; k < 25; k++) {
				double cx = side * ((k % 5) + 0.5 + 0.2 * sin(k * 1.7)) / 5;
				double cy = side * ((k / 5) + 0.5 + 0.2 * cos(k * 2.3)) / 5;
				if (hypot(x - cx, y - cy) < 0.06 * side)
					v = 1;
			}
			img[j * w + i] = (float)v;
		}
	const int r = (int)ceil(DIAMETER / 2 / e->sx);
	for (size_t j = 0; j < w; j++)
		for (size_t i = 0; i < w; i++) {
			double s = 0, s2 = 0, n = 0;
			for (int dj = -r; dj <= r; dj++)
				for (int di = -r; di <= r; di++) {
					long ii = (long)i + di, jj = (long)j + dj;
					if (di * di + dj * dj > r * r || ii < 0 || jj < 0 || ii >= (long)w || jj >= (long)w)
						continue;
					double v = img[(size_t)jj * w + (size_t)ii];
					s += v;
					s2 += v * v;
					n++;
				}
			double mean = s / n;
			e->v[j * w + i] = (float)sqrt(MAX(s2 / n - mean * mean, 0.0));
		}
	return 0;
}

static int run_case(size_t n, place_method_t method, double lambda, unsigned steps)
{
	place_params_t p;
	place_params_init(&p);
	p.method = method;
	p.width = p.height = plate_side(n);
	p.margin = MARGIN;
	p.diameter = DIAMETER;
	p.wall = WALL;
	p.n_pits = n;
	p.lambda = lambda;
	p.seed = 1;
	if (method == PLACE_PAPER)
		p.iterations = n > 50000 ? 20 : 50;
	if (steps)
		p.iterations = steps;
	_cleanup_raster_ raster_t e = { 0 };
	if (synthetic_error_map(p.width, &e) < 0)
		return 1;
	if (lambda > 0)
		p.error_map = &e;
	place_result_t r;
	char err[512];
	const double t0 = now(), c0 = cpu_seconds();
	int rc = place_pits(&p, &r, err, sizeof err);
	const double t = now() - t0, cpu = cpu_seconds() - c0;
	if (rc < 0) {
		fprintf(stderr, "placement failed: %s\n", err);
		return 1;
	}
	double mean_e = 0;
	for (size_t i = 0; i < r.n; i++)
		mean_e += raster_sample(&e, r.x[i], r.y[i]) / (double)r.n;
	printf("%-6s %7zu %4g %8.2f %6u %10.2e %7.3f %7zu %6zu %8.5f %7.2f", place_method_name(method), r.n, lambda,
	       t, r.iterations_run, r.capacity_error, r.min_spacing_norm, r.repaired, r.dropped, mean_e, cpu);
	fflush(stdout);
	place_result_free(&r);
	return 0;
}

/* ψ6 and the border band of a placement: pits two pitches inside are the
 * interior. */
static int order_of(const place_result_t *r, const planner_target_t *t, pattern_order_t *o)
{
	return pattern_bond_order(r->x, r->y, r->n, t->x0, t->y0, t->x1, t->y1, 2 * t->pitch, o);
}

static void print_spectrum(const place_result_t *r, const planner_target_t *t)
{
	pattern_spectrum_t sp;
	if (pattern_spectrum(r->x, r->y, r->n, t->x0, t->y0, t->x1, t->y1, 60, 0.05, &sp) < 0)
		return;
	printf("  spectrum (|f| in 1/h: ring mean P), largest single P at |f| >= 0.5: %.1f at %.2f\n ", sp.peak,
	       sp.peak_f);
	for (size_t k = 1; k < sp.bins; k += 2)
		printf(" %.2f:%.2f", ((double)k + 0.5) * sp.bin_width, (sp.power[k] + sp.power[k + 1 < sp.bins ? k + 1 : k]) / 2);
	printf("\n");
}

/* One photo, planned as `pitmill plan` would (130 x 130 mm wood, 5 mm
 * margin, n pits), placed with λ (in units of the image's mean E). Only the
 * placement is on the clock. */
static int run_photo(const char *image, size_t n, place_method_t method, double lambda, unsigned steps, bool spectrum)
{
	planner_options_t o;
	planner_options_init(&o);
	o.material = "etc/materials/wood.material";
	o.n_pits = n;
	o.method = method;
	o.lambda = lambda;
	o.seed = 3;
	o.iterations = steps;
	char err[1024];
	image_source_t src = { .path = image, .fd = -1 };
	planner_target_t t;
	if (planner_prepare(&o, &src, NULL, &t, err, sizeof err) < 0)
		return fprintf(stderr, "bench/placement: %s: %s\n", image, err), 1;
	place_result_t r = { 0 };
	const double t0 = now(), c0 = cpu_seconds();
	int rc = planner_place(&o, &t, NULL, &r, err, sizeof err);
	const double wall = now() - t0, cpu = cpu_seconds() - c0;
	if (rc < 0)
		return fprintf(stderr, "bench/placement: %s\n", err), 1;
	pattern_order_t ord;
	if (order_of(&r, &t, &ord) < 0)
		return fprintf(stderr, "bench/placement: no interior pits\n"), 1;
	double mean_e = 0;
	for (size_t i = 0; i < r.n; i++)
		mean_e += raster_sample(&t.errmap, r.x[i], r.y[i]) / (double)r.n;
	const char *base = strrchr(image, '/') ? strrchr(image, '/') + 1 : image;
	printf("%-14s %-5s %6zu %4g %7.2f %7.2f %5u %9.1e %6.3f %6.3f %6.3f %6.3f %9.5f", base, place_method_name(method), r.n,
	       lambda, wall, cpu, r.iterations_run, r.capacity_error, r.min_spacing_norm, ord.local, ord.global,
	       ord.nn_border / ord.nn_interior, mean_e);
	if (spectrum) {
		printf("\n");
		print_spectrum(&r, &t);
	}
	fflush(stdout);
	place_result_free(&r);
	planner_target_free(&t);
	return 0;
}

/* Every photo at λ = 0 and λ, each case in its own process; the last
 * column is mean E at the pits over its λ = 0 value. */
static int photos(char **images, size_t n_images, size_t n, place_method_t method, double lambda, unsigned steps,
		  bool spectrum)
{
	printf("image          method     N    λ  wall_s   cpu_s iters  capacity    δ_X  ψ6loc  ψ6glo  band   mean_E  ÷λ0\n");
	for (size_t i = 0; i < n_images; i++)
		for (int l = 0; l < 2; l++) {
			fflush(stdout);
			int fd[2];
			if (pipe(fd) < 0)
				return perror("pipe"), 1;
			pid_t pid = fork();
			if (pid < 0)
				return perror("fork"), 1;
			if (pid == 0) {
				close(fd[0]);
				dup2(fd[1], STDOUT_FILENO);
				_exit(run_photo(images[i], n, method, l ? lambda : 0, steps, spectrum));
			}
			close(fd[1]);
			char line[8192] = "";
			ssize_t got = 0, k;
			while (got < (ssize_t)sizeof line - 1 && (k = read(fd[0], line + got, sizeof line - 1 - (size_t)got)) > 0)
				got += k;
			close(fd[0]);
			line[got] = 0;
			int status;
			if (waitpid(pid, &status, 0) < 0 || !WIFEXITED(status) || WEXITSTATUS(status))
				return fprintf(stderr, "case failed\n"), 1;
			static double e0;
			const char *last = strrchr(line, ' ');
			const double e = spectrum ? 0 : (last ? strtod(last, NULL) : 0);
			if (!l)
				e0 = e;
			printf("%s", line);
			if (!spectrum)
				printf(" %5.2f\n", e0 > 0 ? e / e0 : 0);
		}
	return 0;
}

/* ---------------------------------------------------------------- figures */

static const colour_t WHITE = { 1, 1, 1 }, BLACK = { 0, 0, 0 }, GREY = { 0.5f, 0.5f, 0.5f };
static const colour_t CURVE[3] = { { 0.8f, 0.1f, 0.05f }, { 0.02f, 0.2f, 0.8f }, { 0.05f, 0.5f, 0.05f } };

/* The three placements the figures show, on one prepared photo. */
static int place_three(const char *image, size_t n, planner_target_t *t, place_result_t r[3])
{
	static const struct { place_method_t method; bool weighted; } cases[3] = {
		{ PLACE_HEX, false }, { PLACE_CCPD, false }, { PLACE_CCPD, true } };
	planner_options_t o;
	planner_options_init(&o);
	const double lambda = o.lambda;
	o.material = "etc/materials/wood.material";
	o.n_pits = n;
	o.seed = 3;
	char err[1024];
	image_source_t src = { .path = image, .fd = -1 };
	if (planner_prepare(&o, &src, NULL, t, err, sizeof err) < 0)
		return fprintf(stderr, "bench/placement: %s: %s\n", image, err), -1;
	for (int k = 0; k < 3; k++) {
		o.method = cases[k].method;
		o.lambda = cases[k].weighted ? lambda : 0;
		if (planner_place(&o, t, NULL, &r[k], err, sizeof err) < 0)
			return fprintf(stderr, "bench/placement: %s\n", err), -1;
	}
	return 0;
}

/* Ring-mean spectra of hex, ccpd λ = 0 and ccpd at the default λ, log
 * scale 0.01-100, |f| 0-3 / h. */
static int spectrum_figure(const planner_target_t *t, const place_result_t r[3], const char *path)
{
	const size_t W = 900, H = 520, x0 = 70, y0 = 20, pw = 800, ph = 440;
	_cleanup_canvas_ canvas_t c = { 0 };
	if (canvas_alloc(&c, W, H, WHITE) < 0)
		return -1;
	const double lmin = -2, lmax = 2;
	for (int d = (int)lmin; d <= (int)lmax; d++) {
		const double y = (double)y0 + (double)ph * (lmax - d) / (lmax - lmin);
		canvas_line(&c, (double)x0, y, (double)(x0 + pw), y, 1, GREY);
		char label[16];
		snprintf(label, sizeof label, "%g", pow(10, d));
		canvas_text(&c, 8, y - 7, 3, BLACK, label);
	}
	for (int f = 0; f <= 3; f++) {
		const double x = (double)x0 + (double)pw * f / 3.0;
		canvas_line(&c, x, (double)y0, x, (double)(y0 + ph), 1, GREY);
		char label[16];
		snprintf(label, sizeof label, "%d/h", f);
		canvas_text(&c, x - 12, (double)(y0 + ph + 8), 3, BLACK, label);
	}
	static const char *const names[3] = { "hex", "ccpd lambda 0", "ccpd lambda 4" };
	for (int k = 0; k < 3; k++) {
		pattern_spectrum_t sp;
		if (pattern_spectrum(r[k].x, r[k].y, r[k].n, t->x0, t->y0, t->x1, t->y1, 120, 0.025, &sp) < 0)
			return -1;
		double px = 0, py = 0;
		for (size_t b = 1; b < sp.bins; b++) {
			const double l = CLAMP(log10(MAX(sp.power[b], 1e-9)), lmin, lmax);
			const double x = (double)x0 + (double)pw * ((double)b + 0.5) * sp.bin_width / 3.0;
			const double y = (double)y0 + (double)ph * (lmax - l) / (lmax - lmin);
			if (b > 1)
				canvas_line(&c, px, py, x, y, 3, CURVE[k]);
			px = x;
			py = y;
		}
		canvas_fill_rect(&c, 560, 40.0 + 30 * k, 590, 46.0 + 30 * k, CURVE[k]);
		canvas_text(&c, 600, 34.0 + 30 * k, 3, BLACK, names[k]);
	}
	char err[256];
	return canvas_write_png(&c, path, err, sizeof err) < 0 ? fprintf(stderr, "%s\n", err), -1 : 0;
}

/* E over a square of the plate (white 0, black 3 x its mean) and the pits
 * of ccpd at λ = 0 (left) and at the default λ (right) on it. */
static int lambda_figure(const planner_target_t *t, const place_result_t r[3], const char *path)
{
	const double side = 16, cx = (t->x0 + t->x1) / 2, cy = (t->y0 + t->y1) / 2;
	const double bx = cx - side / 2, by = cy - side / 2, scale = 30; /* px per mm */
	const size_t panel = (size_t)(side * scale), gap = 20, W = 3 * panel + 2 * gap, H = panel + 40;
	_cleanup_canvas_ canvas_t c = { 0 };
	if (canvas_alloc(&c, W, H, WHITE) < 0)
		return -1;
	static const char *const titles[3] = { "e / mean e", "pits at lambda 0", "pits at lambda 4" };
	for (int k = 0; k < 3; k++) {
		const double ox = (double)k * (double)(panel + gap);
		for (size_t j = 0; j < panel; j++)
			for (size_t i = 0; i < panel; i++) {
				const double x = bx + ((double)i + 0.5) / scale, y = by + side - ((double)j + 0.5) / scale;
				const double e = t->error_scale > 0 ? raster_sample(&t->errmap, x, y) / t->error_scale : 0;
				const float v = (float)CLAMP(1 - e / 3, 0.0, 1.0), fade = k ? 0.45f : 1.0f;
				const colour_t g = { 1 - fade * (1 - v), 1 - fade * (1 - v), 1 - fade * (1 - v) };
				canvas_fill_rect(&c, ox + (double)i, 40.0 + (double)j, ox + (double)i + 1, 41.0 + (double)j, g);
			}
		canvas_text(&c, ox + 4, 10, 3, BLACK, titles[k]);
		if (!k)
			continue;
		const place_result_t *p = &r[k];
		for (size_t i = 0; i < p->n; i++)
			if (p->x[i] > bx && p->x[i] < bx + side && p->y[i] > by && p->y[i] < by + side)
				canvas_disc(&c, ox + (p->x[i] - bx) * scale, 40 + (by + side - p->y[i]) * scale, 0.2 * scale,
					    CURVE[k]);
	}
	char err[256];
	return canvas_write_png(&c, path, err, sizeof err) < 0 ? fprintf(stderr, "%s\n", err), -1 : 0;
}

/* E at pit scale: the fraction of the plate in bins of E / mean E. An image
 * whose E is spread evenly (most of the plate near the mean) leaves an
 * equal-area placement nowhere lower to go. */
static int histogram(const char *image, size_t n)
{
	planner_options_t o;
	planner_options_init(&o);
	o.material = "etc/materials/wood.material";
	o.n_pits = n;
	char err[1024];
	image_source_t src = { .path = image, .fd = -1 };
	planner_target_t t;
	if (planner_prepare(&o, &src, NULL, &t, err, sizeof err) < 0)
		return fprintf(stderr, "bench/placement: %s: %s\n", image, err), 1;
	enum { BINS = 12 };
	double count[BINS] = { 0 };
	const size_t pixels = t.errmap.width * t.errmap.height;
	for (size_t k = 0; k < pixels; k++)
		count[MIN((size_t)(t.errmap.v[k] / t.error_scale / 0.25), (size_t)BINS - 1)] += 1.0 / (double)pixels;
	printf("%s: E / mean E (mean E %.5f), fraction of the plate per bin of 0.25:\n ", image, t.error_scale);
	for (int b = 0; b < BINS; b++)
		printf(" %s%.2f:%.3f", b == BINS - 1 ? ">=" : "", b * 0.25, count[b]);
	printf("\n");
	planner_target_free(&t);
	return 0;
}

static int figures(const char *dir, size_t n, const char *image)
{
	planner_target_t t;
	place_result_t r[3] = { { 0 } };
	char spectrum[4096], lambda[4096];
	snprintf(spectrum, sizeof spectrum, "%s/placement-spectrum.png", dir);
	snprintf(lambda, sizeof lambda, "%s/lambda-scale.png", dir);
	int rc = place_three(image, n, &t, r) < 0 || spectrum_figure(&t, r, spectrum) < 0 || lambda_figure(&t, r, lambda) < 0;
	for (int k = 0; k < 3; k++)
		place_result_free(&r[k]);
	planner_target_free(&t);
	if (!rc)
		printf("wrote %s and %s\n", spectrum, lambda);
	return rc;
}

int main(int argc, char **argv)
{
	size_t sizes[8] = { 10000, 100000 }, n_sizes = 2;
	int only_method = -1;
	double only_lambda = -1;
	unsigned steps = 0;
	bool photo = false, spectrum = false;
	const char *figure_dir = NULL;
	bool hist = false;
	for (int opt; (opt = getopt(argc, argv, "m:l:i:psf:H")) != -1;) {
		place_method_t m;
		if (opt == 'H')
			hist = true;
		else if (opt == 'f')
			figure_dir = optarg;
		else if (opt == 'p' || opt == 's')
			photo = true, spectrum |= opt == 's';
		else if (opt == 'm' && place_method_from_name(optarg, &m) == 0 && m != PLACE_HEX)
			only_method = m == PLACE_PAPER;
		else if (opt == 'l' && (only_lambda = strtod(optarg, NULL)) >= 0)
			continue;
		else if (opt == 'i' && (steps = (unsigned)strtoul(optarg, NULL, 10)) > 0)
			continue;
		else
			return fprintf(stderr, "usage: %s [-m ccpd|paper] [-l LAMBDA] [-i STEPS] [N ...]\n"
					       "       %s -p|-s [-m ccpd|paper] [-l LAMBDA] N IMAGE ...\n"
					       "       %s -f DIR N IMAGE\n"
					       "       %s -H N IMAGE ...\n", argv[0], argv[0], argv[0], argv[0]), 2;
	}
	for (int i = optind + 1; hist && i < argc; i++)
		if (histogram(argv[i], strtoul(argv[optind], NULL, 10)))
			return 1;
	if (hist)
		return 0;
	if (figure_dir)
		return argc - optind == 2 ? figures(figure_dir, strtoul(argv[optind], NULL, 10), argv[optind + 1])
					  : (fprintf(stderr, "%s -f DIR N IMAGE\n", argv[0]), 2);
	if (photo) {
		planner_options_t o;
		planner_options_init(&o);
		if (argc - optind < 2)
			return fprintf(stderr, "%s -p: give a pit count and at least one image\n", argv[0]), 2;
		return photos(argv + optind + 1, (size_t)(argc - optind - 1), strtoul(argv[optind], NULL, 10),
			      only_method == 1 ? PLACE_PAPER : PLACE_CCPD, only_lambda >= 0 ? only_lambda : o.lambda, steps,
			      spectrum);
	}
	if (optind < argc) {
		n_sizes = 0;
		for (int i = optind; i < argc && n_sizes < ARRAY_SIZE(sizes); i++)
			sizes[n_sizes++] = strtoul(argv[i], NULL, 10);
	}
	const double lambdas[2] = { 0, 4 };
	printf("method      N   λ   wall_s  iters   capacity  δ_X    repaired dropped  mean_E   cpu_s  max_RSS_MB\n");
	for (size_t s = 0; s < n_sizes; s++)
		for (int m = 0; m < 2; m++)
			for (int l = 0; l < 2; l++) {
				if ((only_method >= 0 && m != only_method) || (only_lambda >= 0 && l > 0))
					continue;
				const double lambda = only_lambda >= 0 ? only_lambda : lambdas[l];
				fflush(stdout);
				pid_t pid = fork();
				if (pid < 0)
					return perror("fork"), 1;
				if (pid == 0)
					_exit(run_case(sizes[s], m ? PLACE_PAPER : PLACE_CCPD, lambda, steps));
				int status;
				struct rusage ru;
				if (wait4(pid, &status, 0, &ru) < 0 || !WIFEXITED(status) || WEXITSTATUS(status))
					return fprintf(stderr, "case failed\n"), 1;
				printf(" %10.0f\n", (double)ru.ru_maxrss / 1024);
			}
	return 0;
}
