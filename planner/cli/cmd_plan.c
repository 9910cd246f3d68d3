/*
 * cmd_plan.c — `pitmill plan` and `pitmill compare`: the planner without
 * a daemon.
 *
 *   pitmill plan IMAGE -o PLAN.json [options]     one plan, its PNGs and metrics
 *   pitmill compare IMAGE [options]               hex, paper and ccpd at one pit
 *                                                 count, each with cell-mean and
 *                                                 fit depths, metrics side by side
 *   pitmill-planner job --report-fd 3 IMAGE -o PLAN.json [options]
 *                                                 pitmilld's planning of one job:
 *                                                 `plan`, with progress and the
 *                                                 error as lines on the report fd
 *
 * Options are one table: each row names the option, says whether it takes a
 * value, and gives the function that checks and applies it, so a new option
 * is one row and one small function. A bad value is refused with the
 * option, the value and what is allowed (exit status 2). IMAGE "-" reads
 * standard input. Progress goes to stderr (on a terminal redrawn in place)
 * unless --quiet.
 */
#include "planner/cli/commands.h"
#include "common/cli_options.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "common/parse.h"
#include "planner/machine.h"
#include "planner/order/order.h"
#include "planner/plan_options.h"
#include "planner/planner.h"

#include <jansson.h>
#include <limits.h>
#include <stdarg.h>
#include <stdbool.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

typedef struct plan_cli {
	planner_options_t opt;
	const char *command;   /* "plan" or "compare" */
	const char *image;
	const char *output;
	const char *metrics_path;
	order_options_t order;  /* the drilling order made after placement */
	const char *machine;    /* profile whose travel times the order minimises */
	int report_fd;          /* `job`: where progress and the error go, else -1 */
	bool quiet;
	bool tty;
	unsigned load_tenths;   /* the tenths of a large image's rows reported decoded */
} plan_cli_t;

/* A refusal of the command line: the message, then -EINVAL. */
#define usage_error(c, ...) (cli_error((c)->command, EXIT_USAGE, __VA_ARGS__), -EINVAL)

/* The numeric options: each row is the field, its bounds and what it is, so
 * the range refused is the range printed. */
#define REAL_OPTION(fn, field, lo, hi, what)                                \
	static int fn(plan_cli_t *c, const char *opt, const char *v)        \
	{                                                                   \
		return cli_real(c->command, opt, v, lo, hi, what, &c->opt.field); \
	}
REAL_OPTION(opt_lambda, lambda, 0, 1e4, "a lambda")
#undef REAL_OPTION

#define COUNT_OPTION(fn, store, lo, hi, what)                             \
	static int fn(plan_cli_t *c, const char *opt, const char *v)        \
	{                                                                   \
		uint64_t n;                                                 \
		int r = cli_count(c->command, opt, v, lo, hi, what, &n);    \
		if (r >= 0)                                                 \
			store;                                              \
		return r;                                                   \
	}
COUNT_OPTION(opt_pits, c->opt.n_pits = (size_t)n, 1, 10000000, "a pit count")
COUNT_OPTION(opt_seed, c->opt.seed = n, 0, 1ull << 53, "a seed")
COUNT_OPTION(opt_max_pixels, c->opt.max_pixels = n, 1, 1ull << 40, "a pixel limit")
#undef COUNT_OPTION

static int opt_output(plan_cli_t *c, const char *opt, const char *v) { c->output = v; return 0; }
static int opt_preview(plan_cli_t *c, const char *opt, const char *v) { c->opt.preview_path = v; return 0; }
static int opt_pitmap(plan_cli_t *c, const char *opt, const char *v) { c->opt.pitmap_path = v; return 0; }
static int opt_metrics(plan_cli_t *c, const char *opt, const char *v) { c->metrics_path = v; return 0; }
static int opt_material(plan_cli_t *c, const char *opt, const char *v) { c->opt.material = v; return 0; }
static int opt_quiet(plan_cli_t *c, const char *opt, const char *v) { c->quiet = true; return 0; }
static int opt_machine(plan_cli_t *c, const char *opt, const char *v) { c->machine = v; return 0; }

static int opt_report_fd(plan_cli_t *c, const char *opt, const char *v)
{
	uint64_t fd;
	int r = cli_count(c->command, opt, v, 3, 1024, "a descriptor", &fd);
	if (r >= 0)
		c->report_fd = (int)fd;
	return r;
}

static int opt_size(plan_cli_t *c, const char *opt, const char *v)
{
	char w[64], h[64], extra;
	if (strlen(v) >= sizeof w || sscanf(v, "%63[^x]x%63[^x]%c", w, h, &extra) != 2 ||
	    parse_real(w, 1, 1e4, &c->opt.width) < 0 || parse_real(h, 1, 1e4, &c->opt.height) < 0)
		return usage_error(c, "%s: '%s' is not WIDTHxHEIGHT in mm (each between 1 and 10000), e.g. 130x130", opt, v);
	return 0;
}

/* The options a submit carries too: checked by their one table
 * (planner/plan_options.h), then set here. */
static int apply_shared(plan_cli_t *c, plan_option_id_t id, double v)
{
	static const fit_mode_t fits[] = { FIT_CONTAIN, FIT_COVER, FIT_STRETCH };
	static const tone_operator_t tones[] = { TONE_LINEAR, TONE_LOCAL };
	static const depth_method_t depths[] = { DEPTH_FIT, DEPTH_CELL_MEAN };
	size_t k = (size_t)v;
	switch (id) {
	case PLAN_OPT_DIAMETER: c->opt.diameter = v; return 0;
	case PLAN_OPT_WALL: c->opt.wall = v; return 0;
	case PLAN_OPT_MARGIN: c->opt.margin = v; return 0;
	case PLAN_OPT_PITCH: c->opt.pitch = v; return 0;
	case PLAN_OPT_FIT: c->opt.fit = fits[k]; return 0;
	case PLAN_OPT_ITERATIONS: c->opt.iterations = (unsigned)v; return 0;
	case PLAN_OPT_TONE: c->opt.tone = tones[k]; return 0;
	case PLAN_OPT_DEPTH: c->opt.depth = depths[k]; return 0;
	case PLAN_OPT_VIEW_SIGMA: c->opt.view_sigma = v; return 0;
	case PLAN_OPT_ORDER: return order_method_from_string(plan_option_specs[id].words[k], &c->order.method);
	case PLAN_OPT__COUNT: break;
	}
	return -EINVAL;
}

static int opt_shared(plan_cli_t *c, const char *opt, const char *v)
{
	const plan_option_spec_t *spec = plan_option_find(opt + 2);
	char why[256];
	double value;
	if (plan_option_parse(spec, v, &value, why, sizeof why) < 0)
		return usage_error(c, "%s: %s", opt, why);
	return apply_shared(c, spec->id, value);
}

static int opt_method(plan_cli_t *c, const char *opt, const char *v)
{
	static const char *const words[] = { "ccpd", "paper", "hex" };
	if (cli_word(c->command, opt, v, words, ARRAY_SIZE(words)) < 0)
		return -EINVAL;
	return place_method_from_name(v, &c->opt.method);
}

static int opt_order_budget(plan_cli_t *c, const char *opt, const char *v)
{
	return cli_real(c->command, opt, v, 0.001, 86400, "a number of seconds", &c->order.budget_s);
}

static int opt_order_kicks(plan_cli_t *c, const char *opt, const char *v)
{
	return cli_count(c->command, opt, v, 0, 1000000000000ull, "a kick count", &c->order.max_kicks);
}

typedef struct option_spec {
	const char *name, *alias;
	const char *value;  /* NULL: a flag */
	int (*apply)(plan_cli_t *c, const char *opt, const char *value);
	bool plan_only;     /* `compare` writes no plan and no pictures */
	const char *help;
} option_spec_t;

static const option_spec_t options[] = {
	{ "--output", "-o", "PLAN.json", opt_output, true, "where to write the plan (required)" },
	{ "--material", NULL, "NAME|FILE", opt_material, false, "material table (default wood)" },
	{ "--size", NULL, "WxH", opt_size, false, "plate size in mm (default 130x130)" },
	{ "--pits", NULL, "N", opt_pits, false, "number of pits (default: a hex pitch of 1.25 (diameter + wall))" },
	{ "--pitch", NULL, "MM", opt_shared, false, NULL },
	{ "--diameter", NULL, "MM", opt_shared, false, NULL },
	{ "--wall", NULL, "MM", opt_shared, false, NULL },
	{ "--margin", NULL, "MM", opt_shared, false, NULL },
	{ "--fit", NULL, "contain|cover|stretch", opt_shared, false, NULL },
	{ "--method", NULL, "ccpd|paper|hex", opt_method, true, "placement (default ccpd)" },
	{ "--lambda", NULL, "L", opt_lambda, false, "edge avoidance exp(-L E / mean E) (default 4)" },
	{ "--iterations", NULL, "K", opt_shared, false, NULL },
	{ "--seed", NULL, "S", opt_seed, false, "random seed (default 1)" },
	{ "--tone", NULL, "linear|local", opt_shared, false, NULL },
	{ "--depth", NULL, "fit|cell-mean", opt_shared, true, NULL },
	{ "--view-sigma", NULL, "S", opt_shared, false, NULL },
	{ "--max-pixels", NULL, "N", opt_max_pixels, false, "refuse images over N values (default 100000000)" },
	{ "--preview", NULL, "P.png", opt_preview, true, "simulated plate" },
	{ "--pitmap", NULL, "M.png", opt_pitmap, true, "pits shaded by depth" },
	{ "--metrics", NULL, "M.json", opt_metrics, false, "metrics as JSON" },
	{ "--order", NULL, "none|serpentine|tsp", opt_shared, true, NULL },
	{ "--machine", NULL, "NAME|FILE", opt_machine, true, "machine profile the order is timed on (default desktop-mill)" },
	{ "--order-kicks", NULL, "N", opt_order_kicks, true, "the tsp search's work (default 50000: the same order every run)" },
	{ "--order-budget", NULL, "S", opt_order_budget, true, "cap the tsp search at S seconds (reported when it cuts)" },
	{ "--quiet", "-q", NULL, opt_quiet, false, "no progress on stderr" },
	{ "--report-fd", NULL, "FD", opt_report_fd, true, NULL }, /* `job` only: pitmilld's pipe */
};

static void print_help(const char *command)
{
	bool compare = !strcmp(command, "compare");
	printf("usage: pitmill %s IMAGE%s [options]\n\n", command, compare ? "" : " -o PLAN.json");
	if (compare)
		printf("Plans hex, paper and ccpd placements at the same pit count, each with cell-mean and fit\n"
		       "depths, and prints their metrics side by side.\n\n");
	for (size_t i = 0; i < ARRAY_SIZE(options); i++) {
		const char *help = options[i].apply == opt_shared ? plan_option_find(options[i].name + 2)->help
								    : options[i].help;
		if ((compare && options[i].plan_only) || !help)
			continue;
		char left[64];
		snprintf(left, sizeof left, "%s%s%s%s%s", options[i].alias ? options[i].alias : "",
			 options[i].alias ? ", " : "", options[i].name, options[i].value ? " " : "",
			 options[i].value ? options[i].value : "");
		printf("  %-34s %s\n", left, help);
	}
	printf("\nIMAGE '-' reads standard input. Formats: anything OpenImageIO reads.\n");
}

/* 0, 1 (--help was printed) or -EINVAL (message printed). */
static int parse_args(plan_cli_t *c, int argc, char **argv)
{
	bool compare = !strcmp(c->command, "compare");
	for (int i = 1; i < argc; i++) {
		const char *arg = argv[i];
		if (!strcmp(arg, "--help") || !strcmp(arg, "-h")) {
			print_help(c->command);
			return 1;
		}
		if (arg[0] != '-' || !strcmp(arg, "-")) {
			if (c->image)
				return usage_error(c, "one IMAGE only ('%s' and '%s')", c->image, arg);
			c->image = arg;
			continue;
		}
		const char *eq = strchr(arg, '=');
		size_t name_len = eq ? (size_t)(eq - arg) : strlen(arg);
		const option_spec_t *spec = NULL;
		for (size_t k = 0; k < ARRAY_SIZE(options) && !spec; k++)
			if ((strlen(options[k].name) == name_len && !strncmp(arg, options[k].name, name_len)) ||
			    (options[k].alias && !strcmp(arg, options[k].alias)))
				spec = &options[k];
		if (!spec)
			return usage_error(c, "unknown option '%s'", arg);
		if (compare && spec->plan_only)
			return usage_error(c, "%s is not for compare: it runs every placement and depth method and "
					   "writes only a table (and --metrics)", spec->name);
		const char *value = NULL;
		if (spec->value) {
			if (eq)
				value = eq + 1;
			else if (i + 1 < argc)
				value = argv[++i];
			else
				return usage_error(c, "%s needs a value (%s)", spec->name, spec->value);
		} else if (eq) {
			return usage_error(c, "%s takes no value", spec->name);
		}
		int r = spec->apply(c, spec->name, value);
		if (r < 0)
			return r;
	}
	if (!c->image)
		return usage_error(c, "no IMAGE given");
	if (!compare && !c->output)
		return usage_error(c, "no output: give -o PLAN.json");
	if (c->opt.n_pits && c->opt.pitch > 0)
		return usage_error(c, "--pits and --pitch both given; choose one");
	if (!strcmp(c->command, "job") != (c->report_fd >= 0))
		return usage_error(c, "--report-fd is for `job` (pitmilld's planning), which needs it");
	return 0;
}

/* ------------------------------------------------------------ progress */

/* `job`: "progress STAGE FRACTION" lines, the fraction of the whole job
 * (placement is most of it), which pitmilld passes on to its clients. */
static void report_progress(const plan_cli_t *c, const char *stage, double within)
{
	static const struct { const char *stage; double from, to; } stages[] = {
		{ "load", 0.00, 0.05 },  { "tone", 0.05, 0.08 },    { "errmap", 0.08, 0.12 },
		{ "place", 0.12, 0.85 }, { "depth", 0.85, 0.88 },   { "metrics", 0.88, 0.90 },
		{ "preview", 0.90, 0.93 }, { "order", 0.93, 0.98 }, { "save", 0.98, 1.00 },
	};
	for (size_t i = 0; i < ARRAY_SIZE(stages); i++)
		if (!strcmp(stage, stages[i].stage)) {
			dprintf(c->report_fd, "progress %s %.4f\n", stage,
				stages[i].from + within * (stages[i].to - stages[i].from));
			return;
		}
}

static void on_progress(void *ud, const char *stage, unsigned step, unsigned total, double capacity_error)
{
	plan_cli_t *c = ud;
	if (c->report_fd >= 0) {
		report_progress(c, stage, total ? (double)step / total : 0);
		return;
	}
	if (c->quiet)
		return;
	if (!strcmp(stage, "load") && step > 0) {
		/* a large image decodes band by band; one band needs no report */
		if (step == total && c->tty)
			fprintf(stderr, "\r\033[K");
		else if (c->tty)
			fprintf(stderr, "\r\033[Kload: row %u of %u", step, total);
		else if (step < total && step * 10ull / total > c->load_tenths) {
			c->load_tenths = (unsigned)(step * 10ull / total);
			fprintf(stderr, "load: row %u of %u\n", step, total);
		}
		return;
	}
	if (!strcmp(stage, "place")) {
		if (c->tty)
			fprintf(stderr, "\r\033[Kplace: iteration %u/%u, capacity error %.3g", step, total, capacity_error);
		else if (step % 10 == 0 || step == total)
			fprintf(stderr, "place: iteration %u/%u, capacity error %.3g\n", step, total, capacity_error);
		return;
	}
	fprintf(stderr, "%s%s...\n", c->tty ? "\r\033[K" : "", stage);
}

static void image_source_for(const char *image, image_source_t *src)
{
	*src = (image_source_t){ .fd = -1, .name = image };
	if (!strcmp(image, "-")) {
		src->fd = STDIN_FILENO;
		src->name = "standard input";
	} else {
		src->path = image;
	}
}

/* A FIFO's reader waits until something writes into it: say so, rather
 * than sit silently at "load...". */
static void announce_fifo_wait(const plan_cli_t *c)
{
	struct stat st;
	/* a process substitution, <(...), always has its writer */
	if (c->report_fd < 0 && strcmp(c->image, "-") && strncmp(c->image, "/dev/fd/", 8) &&
	    strncmp(c->image, "/proc/self/fd/", 14) && stat(c->image, &st) == 0 && S_ISFIFO(st.st_mode))
		fprintf(stderr, "pitmill %s: %s is a FIFO: waiting for a program to write the image into it "
			"(Ctrl-C to stop)\n", c->command, c->image);
}

static int write_text(const char *path, const char *text)
{
	int r = write_output_file(path, text, strlen(text), 0644);
	if (r < 0)
		fprintf(stderr, "pitmill: %s: cannot write: %s\n", path, strerror(-r));
	return r;
}

/* Defaults, then the command line. Returns -1 to go on, else the exit status. */
static int cli_setup(plan_cli_t *c, const char *command, int argc, char **argv, image_source_t *src)
{
	*c = (plan_cli_t){ .command = command, .tty = isatty(STDERR_FILENO), .report_fd = -1 };
	planner_options_init(&c->opt);
	if (strcmp(command, "job"))
		c->opt.max_pixels_hint = "--max-pixels N";
	/* a plan is reproducible: the same image and options give the same plan,
	 * so the search is bounded by its kicks; a time budget is only a cap */
	order_options_init(&c->order);
	int r = parse_args(c, argc, argv);
	if (r != 0)
		return r > 0 ? EXIT_OK : EXIT_USAGE;
	/* every output is checked before the work, so a run is never wasted on one that cannot be written */
	const char *outputs[] = { c->output, c->opt.preview_path, c->opt.pitmap_path, c->metrics_path };
	char err[2 * PATH_MAX + 256];
	if (output_paths_check(outputs, ARRAY_SIZE(outputs), err, sizeof err) < 0)
		return cli_error(c->command, EXIT_FAILED, "%s", err);
	image_source_for(c->image, src);
	announce_fifo_wait(c);
	return -1;
}

/* ------------------------------------------------------------ plan */

/* A failure of `plan` or `job`: the message on stderr and, for `job`, as the
 * one "error" line pitmilld reports (newlines would split it). */
_printf_(2, 3) static int plan_failed(const plan_cli_t *c, const char *fmt, ...)
{
	char msg[1200];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	fprintf(stderr, "%spitmill %s: %s\n", c->tty && !c->quiet ? "\n" : "", c->command, msg);
	if (c->report_fd >= 0) {
		for (char *p = msg; *p; p++)
			if (*p == '\n')
				*p = ' ';
		dprintf(c->report_fd, "error %s\n", msg);
	}
	return EXIT_FAILED;
}

/* The metrics a job keeps: the planner's, and the drilling order's. */
static int write_job_metrics(const plan_cli_t *c, const plan_t *plan, const order_report_t *rep)
{
	json_t *m = json_pack("{s:o*,s:{s:f,s:f,s:f,s:f}}", "planner",
			      plan->metrics_json ? json_loads(plan->metrics_json, 0, NULL) : NULL, "order", "length_mm",
			      rep->length_mm, "bound_mm", rep->bound_mm, "ratio", rep->ratio, "travel_s", rep->travel_s);
	_cleanup_free_ char *text = m ? json_dumps(m, JSON_INDENT(2) | JSON_SORT_KEYS) : NULL;
	json_decref(m);
	return text ? write_text(c->metrics_path, text) : -ENOMEM;
}

static int run_plan(plan_cli_t *c, const image_source_t *src)
{
	planner_progress_t progress = { on_progress, c };
	_cleanup_plan_ plan_t plan;
	char err[1024] = "";
	int r = planner_run(&c->opt, src, &progress, &plan, err, sizeof err);
	if (r < 0)
		return plan_failed(c, "%s", err[0] ? err : strerror(-r));
	/* the order starts where the machine starts and times its hops */
	machine_t machine;
	if (machine_load(&machine, c->machine ? c->machine : "desktop-mill", err, sizeof err) < 0) {
		if (c->machine)
			return plan_failed(c, "--machine: %s", err);
		machine_init_grbl_default(&machine);
	}
	order_options_for_machine(&c->order, &machine);
	order_report_t rep;
	if (order_plan(&plan, &c->order, &rep, err, sizeof err) < 0)
		return plan_failed(c, "%s", err);
	order_budget_note(&rep, &c->order, err, sizeof err);
	if (err[0] && c->report_fd < 0)
		fprintf(stderr, "%spitmill %s: %s\n", c->tty ? "\r\033[K" : "", c->command, err);
	on_progress(c, "save", 0, 1, 0);
	if ((r = plan_save(&plan, c->output)) < 0)
		return plan_failed(c, "%s: cannot write: %s", c->output, strerror(-r));
	if (c->metrics_path && (c->report_fd >= 0 ? write_job_metrics(c, &plan, &rep)
						  : write_text(c->metrics_path, plan.metrics_json)) < 0)
		return c->report_fd >= 0 ? plan_failed(c, "%s: cannot write", c->metrics_path) : EXIT_FAILED;
	if (!c->quiet && c->report_fd < 0) {
		json_t *m = json_loads(plan.metrics_json, 0, NULL);
		fprintf(stderr, "%s%s: %zu pit%s (%s, lambda %g, %s depths), eye-filtered RMSE %.4f, %lld clamped\n",
			c->tty ? "\r\033[K" : "", c->output, plan.n_pits, plan.n_pits == 1 ? "" : "s", plan.method, plan.lambda,
			c->opt.depth == DEPTH_FIT ? "fit" : "cell-mean", json_number_value(json_object_get(m, "rmse_eye_0.5")),
			(long long)json_integer_value(json_object_get(m, "clamped")));
		const double used = json_number_value(json_object_get(m, "albedo_range_used"));
		if (used < 0.5)
			fprintf(stderr, "warning: %s uses %.0f %% of the %s albedo range (less than half): expect a flat, "
				"low-contrast plate\n", c->image, 100 * used, plan.material);
		if (c->opt.n_pits && plan.n_pits != c->opt.n_pits && c->opt.method == PLACE_HEX)
			fprintf(stderr, "%s: %zu pits, not the %zu asked for: the hex grid lays whole rows\n", c->output,
				plan.n_pits, c->opt.n_pits);
		json_decref(m);
	}
	return EXIT_OK;
}

int cmd_plan(int argc, char **argv)
{
	plan_cli_t c;
	image_source_t src;
	int r = cli_setup(&c, "plan", argc, argv, &src);
	return r >= 0 ? r : run_plan(&c, &src);
}

/* pitmilld runs this in a fresh process under its resource limits for
 * every submitted image (daemon/plan_job.c): the image is untrusted, and
 * whatever it does to this process cannot reach the daemon. */
int cmd_plan_job(int argc, char **argv)
{
	plan_cli_t c;
	image_source_t src;
	int r = cli_setup(&c, "job", argc, argv, &src);
	if (r >= 0)
		return r;
	src.name = "the submitted image";
	return run_plan(&c, &src);
}

/* ------------------------------------------------------------ compare */

typedef struct compare_row {
	place_method_t method;
	depth_method_t depth;
	metrics_t m;
} compare_row_t;

static void print_table(const compare_row_t *rows, size_t n, const planner_target_t *t)
{
	printf("%zu pits planned on %.4g x %.4g mm (pitch %.3f mm, albedo %.3f-%.3f)\n\n", t->n_nominal,
	       t->x1 - t->x0, t->y1 - t->y0, t->pitch, t->albedo_lo, t->albedo_hi);
	printf("%-6s %-9s %6s %8s %8s %8s %8s %8s %8s %8s %9s %7s %8s %7s %7s\n", "method", "depth", "pits", "rmse",
	       "eye0.5", "interior", "border", "eye1", "ssim0.5", "ssim1", "cap.err", "deltaX", "E@pits", "pattern",
	       "clamped");
	for (size_t i = 0; i < n; i++) {
		const metrics_t *m = &rows[i].m;
		printf("%-6s %-9s %6zu %8.5f %8.5f %8.5f %8.5f %8.5f %8.4f %8.4f %9.2e %7.3f %8.5f %7.1f %7zu\n",
		       place_method_name(rows[i].method), rows[i].depth == DEPTH_FIT ? "fit" : "cell-mean", m->pits, m->rmse,
		       m->rmse_eye_half, m->rmse_eye_interior, m->rmse_eye_border, m->rmse_eye_one, m->ssim_eye_half,
		       m->ssim_eye_one, m->capacity_error, m->delta_x, m->mean_error_at_pits, m->pattern_visibility,
		       m->clamped);
	}
}

static int write_compare_json(const char *path, const compare_row_t *rows, size_t n)
{
	json_t *arr = json_array();
	for (size_t i = 0; i < n; i++) {
		_cleanup_free_ char *text = NULL;
		if (metrics_to_json(&rows[i].m, &text) < 0)
			continue;
		json_t *o = json_loads(text, 0, NULL);
		json_object_set_new(o, "method", json_string(place_method_name(rows[i].method)));
		json_object_set_new(o, "depth", json_string(rows[i].depth == DEPTH_FIT ? "fit" : "cell-mean"));
		json_array_append_new(arr, o);
	}
	_cleanup_free_ char *text = json_dumps(arr, JSON_INDENT(1) | JSON_REAL_PRECISION(8));
	json_decref(arr);
	return text ? write_text(path, text) : -ENOMEM;
}

int cmd_compare(int argc, char **argv)
{
	plan_cli_t c;
	image_source_t src;
	int r = cli_setup(&c, "compare", argc, argv, &src);
	if (r >= 0)
		return r;
	planner_progress_t progress = { on_progress, &c };
	char err[1024] = "";
	planner_target_t t;
	c.opt.pattern_metrics = true;
	if ((r = planner_prepare(&c.opt, &src, &progress, &t, err, sizeof err)) < 0) {
		fprintf(stderr, "pitmill compare: %s\n", err[0] ? err : strerror(-r));
		return EXIT_FAILED;
	}
	/* every method at the count the first (hex) actually placed */
	static const place_method_t methods[] = { PLACE_HEX, PLACE_PAPER, PLACE_CCPD };
	static const depth_method_t depths[] = { DEPTH_CELL_MEAN, DEPTH_FIT };
	compare_row_t rows[ARRAY_SIZE(methods) * ARRAY_SIZE(depths)];
	size_t n_rows = 0;
	for (size_t i = 0; i < ARRAY_SIZE(methods) && r >= 0; i++) {
		planner_options_t o = c.opt;
		o.method = methods[i];
		if (i > 0) {
			o.n_pits = rows[0].m.pits;
			o.pitch = 0;
		}
		_cleanup_place_result_ place_result_t placed = { 0 };
		if ((r = planner_place(&o, &t, &progress, &placed, err, sizeof err)) < 0)
			break;
		for (size_t k = 0; k < ARRAY_SIZE(depths) && r >= 0; k++) {
			_cleanup_plan_ plan_t plan;
			rows[n_rows] = (compare_row_t){ .method = methods[i], .depth = depths[k] };
			r = planner_finish(&o, &t, &placed, depths[k], &progress, &plan, &rows[n_rows].m, err, sizeof err);
			n_rows += r >= 0;
		}
	}
	if (r < 0) {
		fprintf(stderr, "%spitmill compare: %s\n", c.tty && !c.quiet ? "\n" : "", err[0] ? err : strerror(-r));
		planner_target_free(&t);
		return EXIT_FAILED;
	}
	if (c.tty && !c.quiet)
		fprintf(stderr, "\r\033[K");
	print_table(rows, n_rows, &t);
	planner_target_free(&t);
	if (c.metrics_path && write_compare_json(c.metrics_path, rows, n_rows) < 0)
		return EXIT_FAILED;
	return EXIT_OK;
}
