/*
 * test_sample_config.c — etc/pitmill.conf says every key is shown with its
 * default, commented out: this holds it to that. Every "#key = value" line
 * is uncommented and the file loaded as pitmilld loads its configuration;
 * the result must equal an empty file's, section by section (the daemon's
 * keys, [job], [machine] as the session and the program generator read it,
 * [spindle], [hooks]). Examples in the sample are written "# e.g. key =
 * value", which this leaves alone. A default changed in the code, or a
 * sample value that does not parse, fails here.
 */
#include "daemon/config.h"
#include "daemon/program.h"
#include "daemon/session_internal.h"
#include "tests/harness.h"

#include <grp.h>
#include <stdio.h>
#include <string.h>

/* The groups the sample names: pitmilld refuses a group that does not
 * exist, and this machine need not have them; those lines stay commented
 * and their values are compared as text. */
static char sample_submit_group[64], sample_operator_group[64];

static bool group_line(const char *line)
{
	char key[64], value[64] = "";
	if (sscanf(line, "#%63[a-z_] = %63s", key, value) < 1)
		return false;
	char *dst = !strcmp(key, "submit_group") ? sample_submit_group : !strcmp(key, "operator_group")
		    ? sample_operator_group : NULL;
	if (!dst)
		return false;
	snprintf(dst, sizeof sample_submit_group, "%s", value);
	return !getgrnam(value);
}

/* The sample with its "#key = value" lines uncommented, written to `path`. */
static void uncomment_sample(const char *path)
{
	const char *src = getenv("PITMILL_SOURCE");
	char sample[4096];
	snprintf(sample, sizeof sample, "%s/etc/pitmill.conf", src ? src : ".");
	FILE *in = fopen(sample, "r"), *out = fopen(path, "w");
	ASSERT(in && out);
	char line[1024];
	unsigned keys = 0;
	while (fgets(line, sizeof line, in)) {
		char key[64];
		if (line[0] == '#' && sscanf(line + 1, "%63[a-z_] =", key) == 1 && strstr(line, " =") &&
		    !group_line(line)) {
			fputs(line + 1, out);
			keys++;
		} else
			fputs(line, out);
	}
	fclose(in);
	fclose(out);
	EXPECT_MSG(keys >= 50, "the sample shows %u keys", keys);
}

static void load(const char *path, daemon_config_t *cfg)
{
	char err[1024] = "";
	config_init(cfg);
	int r = config_load(cfg, path, true, err, sizeof err);
	EXPECT_MSG(r == 0, "%s: %s", path, err);
}

TEST(every_key_the_sample_shows_has_its_default_value)
{
	char sample[4096], empty[4096];
	snprintf(sample, sizeof sample, "%s/sample.conf", harness_tmpdir());
	snprintf(empty, sizeof empty, "%s/empty.conf", harness_tmpdir());
	uncomment_sample(sample);
	FILE *f = fopen(empty, "w");
	ASSERT(f);
	fclose(f);
	daemon_config_t a, b;
	load(sample, &a);
	load(empty, &b);

	EXPECT_STR_EQ(a.socket_path, b.socket_path);
	EXPECT_STR_EQ(a.spool_dir, b.spool_dir);
	EXPECT_STR_EQ(sample_submit_group, b.submit_group);
	EXPECT_STR_EQ(sample_operator_group, b.operator_group);
	EXPECT_INT_EQ(a.max_clients, b.max_clients);
	EXPECT_INT_EQ(a.max_line, b.max_line);
	EXPECT_INT_EQ(a.max_inline_line, b.max_inline_line);
	EXPECT_INT_EQ(a.max_output, b.max_output);
	EXPECT_INT_EQ(a.max_image, b.max_image);
	EXPECT_INT_EQ(a.max_queued, b.max_queued);
	EXPECT_INT_EQ(a.planner_address_space, b.planner_address_space);
	EXPECT_INT_EQ(a.planner_cpu_seconds, b.planner_cpu_seconds);
	EXPECT_INT_EQ(a.planner_timeout_usec, b.planner_timeout_usec);
	EXPECT_INT_EQ(a.keep_finished_usec, b.keep_finished_usec);
	EXPECT_INT_EQ(a.approval_required, b.approval_required);
	EXPECT_INT_EQ(a.autostart, b.autostart);
	EXPECT_INT_EQ(a.plate_cycle, b.plate_cycle);
	EXPECT_MSG(!memcmp(&a.job, &b.job, sizeof a.job), "[job] differs from the defaults");
	EXPECT_MSG(!memcmp(&a.spindle_cfg, &b.spindle_cfg, sizeof a.spindle_cfg), "[spindle] differs from the defaults");
	EXPECT_MSG(!memcmp(&a.hooks, &b.hooks, sizeof a.hooks), "[hooks] differs from the defaults");

	mill_config_t ma, mb;
	bool ea, eb;
	machine_policy_t pa, pb;
	char err[1024] = "";
	EXPECT_MSG(machine_config(&a, &ma, &ea, &pa, err, sizeof err) == 0, "[machine]: %s", err);
	EXPECT_OK(machine_config(&b, &mb, &eb, &pb, err, sizeof err));
	EXPECT_INT_EQ(ea, eb);
	EXPECT_STR_EQ(ma.driver, mb.driver);
	EXPECT_STR_EQ(ma.device_buf, mb.device_buf);
	EXPECT_INT_EQ(ma.baud, mb.baud);
	EXPECT_INT_EQ(ma.dtr, mb.dtr);
	EXPECT_INT_EQ(ma.protocol, mb.protocol);
	EXPECT_INT_EQ(ma.check_first, mb.check_first);
	EXPECT_INT_EQ(ma.status_hz, mb.status_hz);
	EXPECT_INT_EQ(ma.stall_timeout_ms, mb.stall_timeout_ms);
	EXPECT_INT_EQ(pa.auto_resume, pb.auto_resume);
	EXPECT_INT_EQ(pa.homing_timeout_usec, pb.homing_timeout_usec);
	EXPECT_MSG(!memcmp(&pa.probe, &pb.probe, sizeof pa.probe), "probe_* differ from the defaults");
	EXPECT_NEAR(pa.jog_feed, pb.jog_feed, 0);

	gcode_options_t ga, gb;
	EXPECT_MSG(daemon_gcode_options(&a, &ga, err, sizeof err) == 0, "[machine] program keys: %s", err);
	EXPECT_OK(daemon_gcode_options(&b, &gb, err, sizeof err));
	EXPECT_MSG(!memcmp(&ga, &gb, sizeof ga), "the program's [machine] keys differ from the defaults");

	machine_t xa, xb;
	EXPECT_MSG(daemon_machine_profile(&a, &xa, err, sizeof err) == 0, "[machine] profile: %s", err);
	EXPECT_OK(daemon_machine_profile(&b, &xb, err, sizeof err));
	EXPECT_STR_EQ(xa.name, xb.name);
	EXPECT_NEAR(xa.spindle_max, xb.spindle_max, 0);
	config_free(&a);
	config_free(&b);
}
