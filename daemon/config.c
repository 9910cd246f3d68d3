/*
 * config.c — see config.h. inih calls one handler per key; the handler
 * dispatches on the section and stops the parse at the first bad value,
 * leaving its message in the parse state.
 */
#include "daemon/config.h"
#include "common/macro.h"
#include "common/parse.h"

#include <grp.h>
#include <ini.h>
#include <string.h>

void config_init(daemon_config_t *cfg)
{
	*cfg = (daemon_config_t){
		.socket_path = strdup(PITMILL_DEFAULT_SOCKET),
		.spool_dir = strdup(PITMILL_DEFAULT_SPOOL),
		.submit_group = strdup("pitmill"),
		.operator_group = strdup("pitmill-operator"),
		.max_clients = 64,
		.max_line = 64 * 1024,
		.max_inline_line = 96u << 20,
		.max_output = 16u << 20,
		.max_image = 64u << 20,
		.max_queued = 100,
		.planner_address_space = 4ull << 30,
		.planner_cpu_seconds = 600,
		.planner_timeout_usec = 900ull * 1000000,
		.keep_finished_usec = 7ull * 86400 * 1000000,
		.approval_required = false,
		.autostart = true,
		.plate_cycle = true,
	};
	params_defaults(&cfg->job);
	spindle_config_defaults(&cfg->spindle_cfg);
	hooks_config_init(&cfg->hooks);
}

static void section_free(config_section_t *s)
{
	for (size_t i = 0; i < s->n; i++) {
		free(s->pairs[i].key);
		free(s->pairs[i].value);
	}
	free(s->pairs);
	*s = (config_section_t){ 0 };
}

void config_free(daemon_config_t *cfg)
{
	free(cfg->socket_path);
	free(cfg->spool_dir);
	free(cfg->submit_group);
	free(cfg->operator_group);
	section_free(&cfg->machine);
	section_free(&cfg->spindle);
	hooks_config_free(&cfg->hooks);
	*cfg = (daemon_config_t){ 0 };
}

struct parse_state {
	daemon_config_t *cfg;
	const char *path;
	unsigned line;
	bool submit_group_set, operator_group_set;
	char err[512];
};

static int section_add(config_section_t *s, const char *key, const char *value, unsigned line)
{
	config_pair_t *n = realloc(s->pairs, (s->n + 1) * sizeof *n);
	if (!n)
		return -ENOMEM;
	s->pairs = n;
	n[s->n] = (config_pair_t){ .key = strdup(key), .value = strdup(value), .line = line };
	if (!n[s->n].key || !n[s->n].value)
		return -ENOMEM;
	s->n++;
	return 0;
}

static int set_string(char **dst, const char *value)
{
	char *c = strdup(value);
	if (!c)
		return -ENOMEM;
	free(*dst);
	*dst = c;
	return 0;
}

/* A table row: key, what is allowed (for the message), and where it goes. */
enum kind { K_UINT, K_SIZE, K_DURATION, K_BOOL };
struct limit_key {
	const char *key;
	enum kind kind;
	uint64_t min, max;
	size_t offset;
	const char *allowed;
};

#define LIMIT(k, kind, lo, hi, field, allowed) { k, kind, lo, hi, offsetof(daemon_config_t, field), allowed }
static const struct limit_key limit_keys[] = {
	LIMIT("max_clients", K_UINT, 1, 10000, max_clients, "an integer 1..10000"),
	LIMIT("max_line", K_SIZE, 1024, 16u << 20, max_line, "a size 1K..16M"),
	LIMIT("max_inline_line", K_SIZE, 1024, 1u << 30, max_inline_line, "a size 1K..1G"),
	LIMIT("max_output", K_SIZE, 64 * 1024, 1u << 30, max_output, "a size 64K..1G"),
	LIMIT("max_image", K_SIZE, 1024, 1u << 30, max_image, "a size 1K..1G"),
	LIMIT("max_queued", K_UINT, 1, 100000, max_queued, "an integer 1..100000"),
	LIMIT("planner_address_space", K_SIZE, 64u << 20, 1ull << 40, planner_address_space, "a size 64M..1024G"),
	LIMIT("planner_cpu_seconds", K_UINT, 1, 86400, planner_cpu_seconds, "an integer 1..86400"),
	LIMIT("planner_timeout", K_DURATION, 1000000, 86400ull * 1000000, planner_timeout_usec,
	      "a duration 1s..1d (e.g. 90s, 15m, 2h)"),
	LIMIT("keep_finished", K_DURATION, 0, 3650ull * 86400 * 1000000, keep_finished_usec,
	      "a duration 0..3650d (e.g. 12h, 7d)"),
};

static int fail(struct parse_state *st, const char *section, const char *key, const char *value,
		const char *allowed)
{
	snprintf(st->err, sizeof st->err, "%s:%u: [%s] %s = \"%s\" is not valid; allowed: %s", st->path, st->line,
		 section, key, value, allowed);
	return 0;
}

static int daemon_key(struct parse_state *st, const char *key, const char *value)
{
	daemon_config_t *cfg = st->cfg;
	if (!strcmp(key, "socket") || !strcmp(key, "spool")) {
		if (value[0] != '/')
			return fail(st, "daemon", key, value, "an absolute path");
		return set_string(!strcmp(key, "socket") ? &cfg->socket_path : &cfg->spool_dir, value) == 0;
	}
	if (!strcmp(key, "submit_group") || !strcmp(key, "operator_group")) {
		bool submit = !strcmp(key, "submit_group");
		(submit ? &st->submit_group_set : &st->operator_group_set)[0] = true;
		return set_string(submit ? &cfg->submit_group : &cfg->operator_group, value) == 0;
	}
	for (size_t i = 0; i < ARRAY_SIZE(limit_keys); i++) {
		const struct limit_key *k = &limit_keys[i];
		if (strcmp(key, k->key))
			continue;
		uint64_t v = 0;
		int r = k->kind == K_UINT ? parse_unsigned(value, 10, k->min, k->max, &v)
			: k->kind == K_SIZE ? parse_size(value, &v)
					    : parse_duration(value, &v);
		if (r < 0 || v < k->min || v > k->max)
			return fail(st, "daemon", key, value, k->allowed);
		char *field = (char *)cfg + k->offset;
		if (k->kind == K_UINT && !strcmp(key, "max_clients"))
			*(unsigned *)field = (unsigned)v;
		else
			*(uint64_t *)field = v;
		return 1;
	}
	snprintf(st->err, sizeof st->err,
		 "%s:%u: [daemon] unknown key \"%s\"; known: socket, spool, submit_group, operator_group%s", st->path,
		 st->line, key, ", max_clients, max_line, max_inline_line, max_output, max_image, max_queued, "
				"planner_address_space, planner_cpu_seconds, planner_timeout, keep_finished");
	return 0;
}

static int job_key(struct parse_state *st, const char *key, const char *value)
{
	if (!strcmp(key, "approval_required") || !strcmp(key, "autostart") || !strcmp(key, "plate_cycle")) {
		bool *dst = !strcmp(key, "autostart")	 ? &st->cfg->autostart
			    : !strcmp(key, "plate_cycle") ? &st->cfg->plate_cycle
							  : &st->cfg->approval_required;
		if (parse_boolean(value, dst) < 0)
			return fail(st, "job", key, value, "yes or no");
		return 1;
	}
	char msg[384];
	if (params_set(&st->cfg->job, key, value, msg, sizeof msg) < 0) {
		snprintf(st->err, sizeof st->err, "%s:%u: [job] %s%s", st->path, st->line, msg,
			 strncmp(msg, "unknown", 7) ? "" : ", approval_required, autostart, plate_cycle");
		return 0;
	}
	return 1;
}

static int handler(void *user, const char *section, const char *key, const char *value, int line)
{
	struct parse_state *st = user;
	if (st->err[0])
		return 0; /* inih may go on after an error: keep the first */
	st->line = (unsigned)line;
	if (!strcmp(section, "daemon"))
		return daemon_key(st, key, value);
	if (!strcmp(section, "job"))
		return job_key(st, key, value);
	if (!strcmp(section, "machine"))
		return section_add(&st->cfg->machine, key, value, st->line) == 0;
	if (!strcmp(section, "spindle")) {
		char msg[384];
		if (spindle_config_set(&st->cfg->spindle_cfg, key, value, msg, sizeof msg) < 0) {
			snprintf(st->err, sizeof st->err, "%s:%u: [spindle] %s", st->path, st->line, msg);
			return 0;
		}
		return section_add(&st->cfg->spindle, key, value, st->line) == 0;
	}
	if (!strcmp(section, "hooks")) {
		char msg[384];
		if (hooks_config_set(&st->cfg->hooks, key, value, msg, sizeof msg) < 0) {
			snprintf(st->err, sizeof st->err, "%s:%u: [hooks] %s", st->path, st->line, msg);
			return 0;
		}
		return 1;
	}
	snprintf(st->err, sizeof st->err, "%s:%d: unknown section [%s]; known: daemon, machine, spindle, job, hooks",
		 st->path, line, section);
	return 0;
}

/* Group names become ids now, so a typo fails at load, not at the first
 * client. A default that does not exist on this system (no sysusers run)
 * only means nobody has that role. */
static int resolve_group(const char *name, bool explicit, gid_t *gid, bool *has, char *err, size_t errsz,
			 const char *key)
{
	*has = false;
	if (!*name)
		return 0;
	struct group *g = getgrnam(name);
	if (g) {
		*gid = g->gr_gid;
		*has = true;
		return 0;
	}
	if (!explicit)
		return 0;
	snprintf(err, errsz, "[daemon] %s = \"%s\": no such group; allowed: an existing group name, or empty for none",
		 key, name);
	return -EINVAL;
}

/* inih with line numbers: the 4-argument handler plus the line counter. */
struct lineno_reader {
	FILE *f;
	struct parse_state *st;
	int line;
};

static char *read_line(char *str, int num, void *stream)
{
	struct lineno_reader *lr = stream;
	char *s = fgets(str, num, lr->f);
	if (s)
		lr->line++;
	return s;
}

static int handler_noline(void *user, const char *section, const char *key, const char *value)
{
	struct lineno_reader *lr = user;
	return handler(lr->st, section, key, value, lr->line);
}

int config_load(daemon_config_t *cfg, const char *path, bool must_exist, char *err, size_t errsz)
{
	_cleanup_fclose_ FILE *f = fopen(path, "re");
	struct parse_state st = { .cfg = cfg, .path = path };
	if (!f) {
		if (errno == ENOENT && !must_exist)
			goto resolve;
		int r = negative_errno();
		snprintf(err, errsz, "cannot open %s: %s", path, strerror(-r));
		return r;
	}
	struct lineno_reader lr = { .f = f, .st = &st };
	int r = ini_parse_stream(read_line, &lr, handler_noline, &lr);
	if (r != 0) {
		if (st.err[0])
			snprintf(err, errsz, "%s", st.err);
		else if (r > 0)
			snprintf(err, errsz, "%s:%d: not an INI line (expected [section] or key = value)", path, r);
		else
			snprintf(err, errsz, "%s: out of memory or unreadable", path);
		return -EINVAL;
	}
	if (cfg->spindle.n > 0) {
		char msg[384];
		if (spindle_config_check(&cfg->spindle_cfg, msg, sizeof msg) < 0) {
			snprintf(err, errsz, "%s: [spindle] %s", path, msg);
			return -EINVAL;
		}
	}
	if (cfg->max_inline_line < cfg->max_line) {
		snprintf(err, errsz, "%s: [daemon] max_inline_line (%llu) must not be below max_line (%llu)", path,
			 (unsigned long long)cfg->max_inline_line, (unsigned long long)cfg->max_line);
		return -EINVAL;
	}
resolve:
	r = resolve_group(cfg->submit_group, st.submit_group_set, &cfg->submit_gid, &cfg->has_submit_gid, err, errsz,
			  "submit_group");
	if (r < 0)
		return r;
	return resolve_group(cfg->operator_group, st.operator_group_set, &cfg->operator_gid, &cfg->has_operator_gid,
			     err, errsz, "operator_group");
}
