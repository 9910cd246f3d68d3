/*
 * progress.c — see progress.h.
 */
#include "client/progress.h"
#include "common/macro.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define LINE_STEP_PERCENT 5

void progress_init(progress_bar_t *p, bool lines)
{
	bool tty = isatty(STDERR_FILENO);
	*p = (progress_bar_t){ .enabled = tty, .lines = lines && !tty, .last_step = -1 };
}

void format_duration(double seconds, char *buf, size_t bufsz)
{
	if (!isfinite(seconds) || seconds < 0) {
		snprintf(buf, bufsz, "?");
		return;
	}
	unsigned long s = (unsigned long)llround(seconds);
	if (s >= 3600)
		snprintf(buf, bufsz, "%lu:%02lu:%02lu", s / 3600, s / 60 % 60, s % 60);
	else
		snprintf(buf, bufsz, "%lu:%02lu", s / 60, s % 60);
}

static void bar(char *buf, double fraction, int width)
{
	int filled = (int)lround(CLAMP(fraction, 0.0, 1.0) * width);
	for (int i = 0; i < width; i++)
		buf[i] = i < filled ? '#' : '-';
	buf[width] = 0;
}

/* A line when the state changed or the pits passed another step. */
static void progress_line(progress_bar_t *p, unsigned job, const char *state, const json_t *progress)
{
	json_t *fraction = json_object_get(progress, "fraction");
	json_int_t done = json_integer_value(json_object_get(progress, "pits_done"));
	json_int_t total = json_integer_value(json_object_get(progress, "pits_total"));
	double f = fraction ? json_number_value(fraction) : total > 0 ? (double)done / (double)total : 0;
	int step = (int)floor(CLAMP(f, 0.0, 1.0) * 100 / LINE_STEP_PERCENT);
	if (!strcmp(state, p->last_state) && step == p->last_step)
		return;
	snprintf(p->last_state, sizeof p->last_state, "%s", state);
	p->last_step = step;
	char when[32], line[256];
	time_t now = time(NULL);
	struct tm tm;
	strftime(when, sizeof when, "%Y-%m-%d %H:%M:%S", localtime_r(&now, &tm));
	const char *stage = json_string_value(json_object_get(progress, "stage"));
	int n;
	if (fraction)
		n = snprintf(line, sizeof line, "job %u %s  %s %.0f%%", job, state, stage ? stage : "", 100 * f);
	else
		n = snprintf(line, sizeof line, "job %u %s  %lld/%lld pits (%.0f%%)", job, state, (long long)done,
			     (long long)total, 100 * f);
	json_t *rate = json_object_get(progress, "pits_per_second"), *eta = json_object_get(progress, "eta_seconds");
	if (rate && n > 0 && (size_t)n < sizeof line)
		n += snprintf(line + n, sizeof line - (size_t)n, "  %.1f pits/s", json_number_value(rate));
	if (eta && n > 0 && (size_t)n < sizeof line) {
		char t[32];
		format_duration(json_number_value(eta), t, sizeof t);
		snprintf(line + n, sizeof line - (size_t)n, "  ETA %s", t);
	}
	printf("%s  %s\n", when, line);
	fflush(stdout);
}

void progress_draw(progress_bar_t *p, unsigned job, const char *state, const json_t *progress)
{
	if (p->lines)
		progress_line(p, job, state, progress);
	if (!p->enabled)
		return;
	char b[41], line[256];
	json_t *fraction = json_object_get(progress, "fraction");
	if (fraction) {
		const char *stage = json_string_value(json_object_get(progress, "stage"));
		bar(b, json_number_value(fraction), 30);
		snprintf(line, sizeof line, "job %u %s  [%s]  %s %3.0f%%", job, state, b, stage ? stage : "",
			 100 * json_number_value(fraction));
	} else {
		json_int_t done = json_integer_value(json_object_get(progress, "pits_done"));
		json_int_t total = json_integer_value(json_object_get(progress, "pits_total"));
		bar(b, total > 0 ? (double)done / (double)total : 0, 30);
		int n = snprintf(line, sizeof line, "job %u %s  [%s]  %lld/%lld pits", job, state, b, (long long)done,
				 (long long)total);
		json_t *rate = json_object_get(progress, "pits_per_second");
		json_t *eta = json_object_get(progress, "eta_seconds");
		if (rate && eta && n > 0 && (size_t)n < sizeof line) {
			char t[32];
			format_duration(json_number_value(eta), t, sizeof t);
			snprintf(line + n, sizeof line - (size_t)n, "  %.1f pits/s  ETA %s", json_number_value(rate), t);
		}
	}
	fprintf(stderr, "\r\033[K%s", line);
	fflush(stderr);
	p->drawn = true;
}

void progress_finish(progress_bar_t *p)
{
	if (p->drawn)
		fputc('\n', stderr);
	p->drawn = false;
}
