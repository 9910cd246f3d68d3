/*
 * cmd_calibrate.c — `pitmill calibrate`: measuring a material (paper §4.1,
 * docs/calibration.md).
 *
 *   pitmill calibrate pattern --material NAME --depths FIRST:LAST:STEP
 *       [--rows-per-depth K] [--pits-per-row N] [--diameter D] [--pitch P]
 *       [--plunge-feed F] [--spindle-rpm S] [--dialect grbl|linuxcnc|mach3]
 *       [--machine PROFILE] -o pattern.nc --layout layout.json [--sheet sheet.png]
 *   pitmill calibrate measure PHOTO --layout layout.json
 *       (--corners x1,y1,x2,y2,x3,y3,x4,y4 | --corners auto)
 *       --reference x,y,w,h --reference-albedo A [--vignette radial|none]
 *       [--name NAME] -o NAME.material [--plot fit.png]
 *
 * `pattern` lays the pattern out (planner/calibrate.c), writes its G-code
 * through the generator every plan goes through (planner/gcode.h), the
 * layout and the sheet. When NAME is a material pitmill already knows, its
 * pit diameter, cell pitch, feed and speed are the defaults. `measure`
 * decodes the photo (sRGB unless the file says linear), measures it and
 * writes the material, its sprites and the plot. A bad option or value
 * exits 2 naming it and what is allowed; a photo that does not show the
 * layout, or a saturated reference, exits 1 with what to do.
 */
#include "planner/cli/commands.h"
#include "common/cli_options.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "common/parse.h"
#include "planner/calibrate/calibrate.h"
#include "planner/output/gcode.h"
#include "planner/image/image.h"
#include "planner/machine.h"
#include "planner/material.h"

#include <getopt.h>
#include <limits.h>
#include <math.h>
#include <string.h>

#define DEFAULT_MACHINE "desktop-mill"

/* Photos up to a 100 Mpixel RGB camera are read; above 40 Mpixel they are
 * box-filtered down while decoding, which keeps a pit many pixels wide. */
static const image_limits_t photo_limits = { .max_pixels = 300000000ull, .max_out_pixels = 40000000ull };
#define NAME_CHARS "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-."

static const char pattern_usage[] =
	"pitmill calibrate pattern --material NAME --depths FIRST:LAST:STEP [--rows-per-depth K] [--pits-per-row N]\n"
	"       [--diameter MM] [--pitch MM] [--plunge-feed MM_PER_MIN] [--spindle-rpm RPM]\n"
	"       [--dialect grbl|linuxcnc|mach3] [--machine PROFILE] -o PATTERN.nc --layout LAYOUT.json [--sheet SHEET.png]";
static const char measure_usage[] =
	"pitmill calibrate measure PHOTO --layout LAYOUT.json (--corners x1,y1,x2,y2,x3,y3,x4,y4 | --corners auto)\n"
	"       --reference x,y,w,h --reference-albedo A [--vignette radial|none] [--name NAME]\n"
	"       -o NAME.material [--plot FIT.png]";

#define usage_error(...) cli_error("calibrate", EXIT_USAGE, __VA_ARGS__)
#define failed(...) cli_error("calibrate", EXIT_FAILED, __VA_ARGS__)

/* `n` comma-separated numbers. */
static bool parse_list(const char *s, double *out, size_t n)
{
	char buf[512];
	if (strlen(s) >= sizeof buf)
		return false;
	strcpy(buf, s);
	char *save = NULL, *tok = strtok_r(buf, ",", &save);
	for (size_t i = 0; i < n; i++, tok = strtok_r(NULL, ",", &save))
		if (!tok || parse_real(tok, -1e9, 1e9, &out[i]) < 0)
			return false;
	return tok == NULL;
}

static bool valid_name(const char *s)
{
	size_t n = strlen(s);
	return n > 0 && n < 64 && !s[strspn(s, NAME_CHARS)];
}

/* FIRST:LAST:STEP into the depths, FIRST = 0. */
static int parse_depths(const char *s, calib_pattern_options_t *o)
{
	double v[3];
	char buf[128];
	if (strlen(s) >= sizeof buf)
		return -EINVAL;
	strcpy(buf, s);
	char *save = NULL, *tok = strtok_r(buf, ":", &save);
	for (int i = 0; i < 3; i++, tok = strtok_r(NULL, ":", &save))
		if (!tok || parse_real(tok, 0, 100, &v[i]) < 0)
			return -EINVAL;
	if (tok || v[0] != 0 || !(v[2] > 0) || !(v[1] > v[0]))
		return -EINVAL;
	double steps = (v[1] - v[0]) / v[2];
	if (fabs(steps - round(steps)) > 1e-6 || round(steps) + 1 > CALIB_MAX_DEPTHS)
		return -ERANGE;
	o->n_depths = (size_t)round(steps) + 1;
	for (size_t i = 0; i < o->n_depths; i++)
		o->depths[i] = v[0] + (double)i * v[2];
	return 0;
}

enum {
	OPT_MATERIAL = 1000, OPT_DEPTHS, OPT_ROWS, OPT_PER_ROW, OPT_DIAMETER, OPT_PITCH, OPT_FEED, OPT_RPM, OPT_DIALECT,
	OPT_MACHINE, OPT_LAYOUT, OPT_SHEET, OPT_CORNERS, OPT_REFERENCE, OPT_ALBEDO, OPT_VIGNETTE, OPT_NAME, OPT_PLOT,
};

/* The real-valued options of `pattern`, one row each: the bounds refused
 * are the bounds printed. */
typedef struct number_option {
	int id;
	const char *name;
	double lo, hi;
	const char *what;
	double *out;
} number_option_t;

static int number_option(const number_option_t *table, size_t n, int id, const char *arg)
{
	for (size_t i = 0; i < n; i++)
		if (table[i].id == id)
			return cli_real("calibrate", table[i].name, arg, table[i].lo, table[i].hi, table[i].what,
					table[i].out);
	return -ENOENT;
}

/* A whole-number option of `pattern` into a size. */
static int count_option(const char *name, const char *arg, uint64_t lo, uint64_t hi, const char *what, size_t *out)
{
	uint64_t v;
	int r = cli_count("calibrate", name, arg, lo, hi, what, &v);
	if (r >= 0)
		*out = (size_t)v;
	return r;
}

/* getopt_long's ':' (a value is missing) or '?' (an unknown option). */
static int bad_option(int c, char **argv)
{
	if (c == ':')
		return usage_error("option '%s' needs a value", argv[optind - 1]);
	return usage_error("unknown option '%s'", argv[optind - 1]);
}

/* Every output writable before the work starts; else the message, -EIO. */
static int check_outputs(const char *const *paths, size_t n)
{
	char err[2 * PATH_MAX + 256];
	if (output_paths_check(paths, n, err, sizeof err) < 0) {
		failed("%s", err);
		return -EIO;
	}
	return 0;
}

/* A known material's pit, cell and cutting data as the pattern's defaults. */
static void material_defaults(const char *name, calib_pattern_options_t *o)
{
	material_t m;
	char err[256];
	if (material_find(&m, name, err, sizeof err) < 0)
		return;
	o->diameter = m.pit_diameter;
	o->pitch = sqrt(2 * m.cell_area / sqrt(3));
	o->plunge_feed = m.plunge_feed;
	o->spindle_rpm = m.spindle_rpm;
	fprintf(stderr, "pitmill calibrate: %s: %.3f mm pits at %.3f mm pitch, %g mm/min, %g rpm (from %s)\n", name,
		o->diameter, o->pitch, o->plunge_feed, o->spindle_rpm, m.path);
}

static int calibrate_pattern(int argc, char **argv)
{
	static const struct option longopts[] = {
		{ "material", required_argument, NULL, OPT_MATERIAL }, { "depths", required_argument, NULL, OPT_DEPTHS },
		{ "rows-per-depth", required_argument, NULL, OPT_ROWS }, { "pits-per-row", required_argument, NULL, OPT_PER_ROW },
		{ "diameter", required_argument, NULL, OPT_DIAMETER }, { "pitch", required_argument, NULL, OPT_PITCH },
		{ "plunge-feed", required_argument, NULL, OPT_FEED }, { "spindle-rpm", required_argument, NULL, OPT_RPM },
		{ "dialect", required_argument, NULL, OPT_DIALECT }, { "machine", required_argument, NULL, OPT_MACHINE },
		{ "layout", required_argument, NULL, OPT_LAYOUT }, { "sheet", required_argument, NULL, OPT_SHEET },
		{ "help", no_argument, NULL, 'h' }, { 0 },
	};
	calib_pattern_options_t o;
	calib_pattern_options_init(&o);
	gcode_options_t g;
	gcode_options_init(&g);
	const char *output = NULL, *layout_path = NULL, *sheet = NULL, *machine_name = DEFAULT_MACHINE;
	const char *depths = NULL;
	/* explicit values win over a known material's, whatever the order on the line */
	double diameter = 0, pitch = 0, feed = 0, rpm = -1;
	const number_option_t numbers[] = {
		{ OPT_DIAMETER, "--diameter", 0.05, 20, "a pit diameter in mm", &diameter },
		{ OPT_PITCH, "--pitch", 0.05, 200, "a pitch in mm", &pitch },
		{ OPT_FEED, "--plunge-feed", 1, 1e5, "a feed in mm/min", &feed },
		{ OPT_RPM, "--spindle-rpm", 0, 1e6, "a speed in rev/min", &rpm },
	};
	for (int c; (c = getopt_long(argc, argv, ":o:h", longopts, NULL)) != -1;) {
		const char *arg = optarg;
		switch (c) {
		case 'o': output = arg; break;
		case 'h': printf("usage: %s\n", pattern_usage); return EXIT_OK;
		case OPT_MATERIAL:
			if (!valid_name(arg))
				return usage_error("--material '%s': expected 1-63 letters, digits, '_', '-' or '.'", arg);
			snprintf(o.material, sizeof o.material, "%s", arg);
			break;
		case OPT_DEPTHS: depths = arg; break;
		case OPT_ROWS:
			if (count_option("--rows-per-depth", arg, 1, 20, "a number of rows", &o.rows_per_depth) < 0)
				return EXIT_USAGE;
			break;
		case OPT_PER_ROW:
			if (count_option("--pits-per-row", arg, 3, 200, "a number of pits", &o.pits_per_row) < 0)
				return EXIT_USAGE;
			break;
		case OPT_DIAMETER:
		case OPT_PITCH:
		case OPT_FEED:
		case OPT_RPM:
			if (number_option(numbers, ARRAY_SIZE(numbers), c, arg) < 0)
				return EXIT_USAGE;
			break;
		case OPT_DIALECT:
			if (gcode_dialect_from_string(arg, &g.dialect) < 0)
				return usage_error("--dialect '%s': allowed grbl, linuxcnc, mach3", arg);
			break;
		case OPT_MACHINE: machine_name = arg; break;
		case OPT_LAYOUT: layout_path = arg; break;
		case OPT_SHEET: sheet = arg; break;
		default: return bad_option(c, argv);
		}
	}
	if (optind != argc)
		return usage_error("unexpected argument '%s'", argv[optind]);
	if (!o.material[0])
		return usage_error("--material NAME is required (the material being calibrated)");
	if (!depths)
		return usage_error("--depths FIRST:LAST:STEP is required, e.g. 0:2.5:0.25");
	int r = parse_depths(depths, &o);
	if (r < 0)
		return usage_error("--depths '%s': expected FIRST:LAST:STEP with FIRST = 0, LAST > 0, STEP > 0 dividing "
				   "LAST, and at most %d depths", depths, CALIB_MAX_DEPTHS);
	if (!output || !layout_path)
		return usage_error("-o PATTERN.nc and --layout LAYOUT.json are required");
	const char *outputs[] = { output, layout_path, sheet };
	if (check_outputs(outputs, ARRAY_SIZE(outputs)) < 0)
		return EXIT_FAILED;
	material_defaults(o.material, &o);
	o.diameter = diameter > 0 ? diameter : o.diameter;
	o.pitch = pitch > 0 ? pitch : diameter > 0 ? diameter + 0.2 : o.pitch;
	o.plunge_feed = feed > 0 ? feed : o.plunge_feed;
	o.spindle_rpm = rpm >= 0 ? rpm : o.spindle_rpm;

	char err[1024];
	_cleanup_calib_layout_ calib_layout_t layout = { 0 };
	if (calib_layout_make(&o, &layout, err, sizeof err) < 0)
		return usage_error("%s", err);
	machine_t m;
	if (machine_load(&m, machine_name, err, sizeof err) < 0)
		return failed("%s", err);
	_cleanup_plan_ plan_t plan;
	plan_init(&plan);
	if ((r = calib_layout_plan(&layout, &plan)) < 0)
		return failed("cannot build the pattern: %s", strerror(-r));
	if (plan_check_manufacturable(&plan, err, sizeof err) < 0)
		return failed("the pattern is not manufacturable: %s", err);
	snprintf(g.job, sizeof g.job, "calibration %.40s", o.material);
	_cleanup_gcode_program_ gcode_program_t prog = { 0 };
	if (gcode_generate(&plan, &m, &g, &prog, err, sizeof err) < 0)
		return failed("%s (--spindle-rpm, --plunge-feed and --machine choose others)", err);
	if ((r = gcode_program_write(&prog, output)) < 0)
		return failed("%s: cannot write the program: %s", output, strerror(-r));
	if (calib_layout_save(&layout, layout_path, err, sizeof err) < 0 ||
	    (sheet && calib_write_sheet(&layout, sheet, err, sizeof err) < 0))
		return failed("%s", err);
	fprintf(strcmp(output, "-") ? stdout : stderr,
		"%s: %zu pits (%zu depths x %zu rows x %zu) and 4 fiducials on a %.1f x %.1f mm plate, %s dialect, "
	       "estimated %.0f s on %s\n", output, layout.n_pits, layout.n_depths, layout.rows_per_depth,
	       layout.pits_per_row, layout.width, layout.height, gcode_dialect_to_string(g.dialect),
	       prog.estimate.total_s, m.name);
	return EXIT_OK;
}

static int calibrate_measure(int argc, char **argv)
{
	static const struct option longopts[] = {
		{ "layout", required_argument, NULL, OPT_LAYOUT }, { "corners", required_argument, NULL, OPT_CORNERS },
		{ "reference", required_argument, NULL, OPT_REFERENCE },
		{ "reference-albedo", required_argument, NULL, OPT_ALBEDO },
		{ "vignette", required_argument, NULL, OPT_VIGNETTE }, { "name", required_argument, NULL, OPT_NAME },
		{ "plot", required_argument, NULL, OPT_PLOT }, { "help", no_argument, NULL, 'h' }, { 0 },
	};
	calib_measure_options_t o = { .vignette = CALIB_VIGNETTE_RADIAL };
	const char *output = NULL, *layout_path = NULL, *plot = NULL, *name = NULL;
	bool have_corners = false, have_reference = false, have_albedo = false;
	for (int c; (c = getopt_long(argc, argv, ":o:h", longopts, NULL)) != -1;) {
		const char *arg = optarg;
		switch (c) {
		case 'o': output = arg; break;
		case 'h': printf("usage: %s\n", measure_usage); return EXIT_OK;
		case OPT_LAYOUT: layout_path = arg; break;
		case OPT_PLOT: plot = arg; break;
		case OPT_CORNERS:
			o.auto_locate = !strcmp(arg, "auto");
			if (!o.auto_locate && !parse_list(arg, &o.corners[0][0], 2 * CALIB_FIDUCIALS))
				return usage_error("--corners '%s': expected auto, or x1,y1,x2,y2,x3,y3,x4,y4: the photo pixels of the "
						   "fiducials at the plate's lower-left (the large one), lower-right, upper-right "
						   "and upper-left", arg);
			have_corners = true;
			break;
		case OPT_REFERENCE:
			if (!parse_list(arg, o.reference, 4) || o.reference[0] < 0 || o.reference[1] < 0 || o.reference[2] < 1 ||
			    o.reference[3] < 1)
				return usage_error("--reference '%s': expected x,y,w,h in photo pixels (x, y >= 0, w, h >= 1)", arg);
			have_reference = true;
			break;
		case OPT_ALBEDO:
			if (parse_real(arg, 1e-3, 1, &o.reference_albedo) < 0)
				return usage_error("--reference-albedo '%s': expected the reference's albedo, in (0, 1]", arg);
			have_albedo = true;
			break;
		case OPT_VIGNETTE:
			if (!strcmp(arg, "radial"))
				o.vignette = CALIB_VIGNETTE_RADIAL;
			else if (!strcmp(arg, "none"))
				o.vignette = CALIB_VIGNETTE_NONE;
			else
				return usage_error("--vignette '%s': allowed radial (fit the lens falloff to the bare surface) or "
						   "none (the photo is flat-fielded)", arg);
			break;
		case OPT_NAME:
			if (!valid_name(arg))
				return usage_error("--name '%s': expected 1-63 letters, digits, '_', '-' or '.'", arg);
			name = arg;
			break;
		default: return bad_option(c, argv);
		}
	}
	if (optind + 1 != argc)
		return usage_error(optind >= argc ? "missing PHOTO" : "one PHOTO expected, got '%s' too",
				   optind < argc ? argv[optind + 1] : "");
	const char *photo_path = argv[optind];
	if (!layout_path || !have_corners || !have_reference || !have_albedo || !output)
		return usage_error("--layout, --corners, --reference, --reference-albedo and -o are all required");
	/* the sprites are written beside the material, so -o must name a file */
	if (!strcmp(output, "-"))
		return usage_error("-o -: the material's sprites are files beside it; name a NAME.material file");
	const char *outputs[] = { output, plot };
	if (check_outputs(outputs, ARRAY_SIZE(outputs)) < 0)
		return EXIT_FAILED;

	char err[1024];
	_cleanup_calib_layout_ calib_layout_t layout = { 0 };
	if (calib_layout_load(&layout, layout_path, err, sizeof err) < 0)
		return failed("%s", err);
	name = name ? name : layout.material;
	if (!valid_name(name))
		return usage_error("the layout's material name '%s' cannot name a material; give --name", name);
	_cleanup_raster_ raster_t photo = { 0 }, clipped = { 0 };
	image_info_t info;
	image_source_t src = { .path = photo_path, .fd = -1 };
	if (image_load_luminance_clipped(&src, &photo_limits, &photo, &clipped, &info, err, sizeof err) < 0)
		return failed("%s", err);
	o.clipped = &clipped;
	/* a photo reduced while decoding: the pixel coordinates given shrink with it */
	for (size_t f = 0; info.reduction > 1 && f < CALIB_FIDUCIALS; f++)
		for (int k = 0; k < 2; k++)
			o.corners[f][k] /= (double)info.reduction;
	for (int k = 0; info.reduction > 1 && k < 4; k++)
		o.reference[k] /= (double)info.reduction;
	_cleanup_calib_result_ calib_result_t res = { 0 };
	int r = calib_measure(&layout, &photo, &o, &res, err, sizeof err);
	if (r < 0)
		return failed("%s: %s", photo_path, err);
	/* every refusal is behind us; the plot goes first, so that a plot that
	 * cannot be written leaves the material as it was */
	material_t m;
	if ((plot && calib_write_plot(&res, plot, err, sizeof err) < 0) ||
	    calib_write_material(&layout, &res, name, output, &m, err, sizeof err) < 0)
		return failed("%s", err);
	printf("%s: %s photo (%zu x %zu, %s), pits placed within %.3f mm RMS; albedo %.3f (bare) to %.3f at %g mm, "
	       "%zu samples, %zu sprites\n", output, info.format, photo.width, photo.height, info.encoding,
	       res.residual_mm, m.albedo[0], material_albedo_at(&m, m.max_depth), m.max_depth, m.n_samples, m.n_sprites);
	return EXIT_OK;
}

int cmd_calibrate(int argc, char **argv)
{
	/* getopt starts afresh on the subcommand's words and reports nothing itself */
	optind = 0;
	opterr = 0;
	if (argc >= 2 && !strcmp(argv[1], "pattern"))
		return calibrate_pattern(argc - 1, argv + 1);
	if (argc >= 2 && !strcmp(argv[1], "measure"))
		return calibrate_measure(argc - 1, argv + 1);
	if (argc >= 2 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h"))) {
		printf("usage: %s\n       %s\n", pattern_usage, measure_usage);
		return EXIT_OK;
	}
	return usage_error("expected 'pattern' or 'measure'%s%s", argc >= 2 ? ", got " : "", argc >= 2 ? argv[1] : "");
}
