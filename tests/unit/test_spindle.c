/*
 * test_spindle.c — the Modbus spindle driver against a real Modbus peer:
 * tests/peers/vfd_server.py (pymodbus) playing each built-in drive, over
 * TCP on 127.0.0.1 and over RTU on a socat pseudo-terminal pair.
 *
 * Each drive goes through the whole life of a job: start, ramp, at speed;
 * the load monitor learning two plunges, then a broken bit and a jam; a
 * drive trip; the server killed (link lost) and started again (link back,
 * spindle stopped first); start again and stop. The drive's own command log
 * is checked too, since that is what the motor saw. Also here: the
 * [spindle] configuration errors, the register syntax, and the load model
 * on its own.
 */
#include "common/fileio.h"
#include "drivers/spindle.h"
#include "tests/harness.h"
#include "tests/peers/vfd_rig.h"

#include <poll.h>

#define TEST_RPM 12000.0 /* 200 Hz at 24000 rpm / 400 Hz */

/* ------------------------------------------------------------ events */

typedef struct recorder {
	spindle_event_t events[128];
	size_t n, seen;
} recorder_t;

static void record(void *userdata, const spindle_event_t *ev)
{
	recorder_t *rec = userdata;
	if (rec->n < ARRAY_SIZE(rec->events))
		rec->events[rec->n++] = *ev;
}

static void pump(spindle_t *sp, unsigned ms)
{
	for (unsigned waited = 0; waited < ms; waited += 10) {
		struct pollfd p = { .fd = spindle_fd(sp), .events = POLLIN };
		if (poll(&p, 1, 10) > 0)
			spindle_dispatch(sp);
	}
}

/* Pumps events until one of `kind` arrives after the last one looked at; a
 * bound for a failing test, not a timing assertion. */
static const spindle_event_t *wait_event(spindle_t *sp, recorder_t *rec, spindle_event_kind_t kind, unsigned max_ms)
{
	for (unsigned waited = 0;; waited += 20) {
		for (size_t i = rec->seen; i < rec->n; i++)
			if (rec->events[i].kind == kind) {
				rec->seen = i + 1;
				return &rec->events[i];
			}
		if (waited >= max_ms)
			return NULL;
		pump(sp, 20);
	}
}

static bool saw_event(const recorder_t *rec, spindle_event_kind_t kind)
{
	for (size_t i = 0; i < rec->n; i++)
		if (rec->events[i].kind == kind)
			return true;
	return false;
}

/* ------------------------------------------------------------ config */

static void set_ok(spindle_config_t *cfg, const char *key, const char *value)
{
	char err[256];
	int r = spindle_config_set(cfg, key, value, err, sizeof err);
	EXPECT_MSG(r == 0, "%s = %s: %s", key, value, err);
}

static void rig_config(const rig_t *r, spindle_config_t *cfg)
{
	char port[16];
	spindle_config_defaults(cfg);
	set_ok(cfg, "driver", "modbus");
	set_ok(cfg, "map", r->map);
	set_ok(cfg, "transport", r->rtu ? "rtu" : "tcp");
	if (r->rtu) {
		set_ok(cfg, "device", r->link_b);
		set_ok(cfg, "baud", "38400");
		set_ok(cfg, "parity", "none"); /* a pty has no parity */
	} else {
		snprintf(port, sizeof port, "%u", r->port);
		set_ok(cfg, "host", "127.0.0.1");
		set_ok(cfg, "port", port);
	}
	set_ok(cfg, "max_rpm", "24000");
	set_ok(cfg, "max_hz", "400");
	set_ok(cfg, "rated_current", "10");
	set_ok(cfg, "settle_ms", "100");
	set_ok(cfg, "at_speed_timeout_ms", "5000");
	set_ok(cfg, "poll_hz", "50");
	set_ok(cfg, "retries", "2");
	set_ok(cfg, "timeout_ms", "100");
	set_ok(cfg, "learn_plunges", "2");
}

/* One plunge with the bit behaving as `tool` (ok, broken, jam). */
static void plunge(rig_t *r, spindle_t *sp, const char *tool, unsigned ms)
{
	char text[64];
	snprintf(text, sizeof text, "cutting=1\ntool=%s\nfault=0\n", tool);
	rig_set_control(r, text);
	spindle_set_cutting(sp, true);
	pump(sp, ms);
	spindle_set_cutting(sp, false);
	rig_set_control(r, "cutting=0\ntool=ok\nfault=0\n");
	pump(sp, 120);
}

/* The whole life of one drive on one link (see the top of the file). */
static void drive_life(const char *map, bool rtu)
{
	if (access(PYTHON, X_OK) || (rtu && access(SOCAT, X_OK)))
		SKIP(rtu ? "needs /usr/bin/python3 (python3-pymodbus) and /usr/bin/socat"
			 : "needs /usr/bin/python3 with python3-pymodbus");
	_cleanup_(rig_stop) rig_t r;
	bool answered = rig_start(&r, harness_tmpdir(), map, rtu, "1000");
	ASSERT(answered);

	spindle_config_t cfg;
	rig_config(&r, &cfg);
	recorder_t rec = { .n = 0 };
	_cleanup_spindle_ spindle_t *sp = NULL;
	ASSERT_OK(spindle_open(&cfg, record, &rec, &sp));

	/* start -> ramp -> at speed */
	ASSERT_OK(spindle_start(sp, TEST_RPM));
	const spindle_event_t *ev = wait_event(sp, &rec, SPINDLE_EVENT_AT_SPEED, 5000);
	ASSERT(ev);
	EXPECT_NEAR(ev->status.output_hz, 200, 4);
	EXPECT_NEAR(ev->status.commanded_rpm, TEST_RPM, 1e-6);
	spindle_status_t st = spindle_status(sp);
	EXPECT(st.comm_ok && st.running && st.at_speed);
	EXPECT_NEAR(st.output_rpm, TEST_RPM, 240);
	EXPECT(st.current_a > 0.5); /* the motor draws idle current */
	_cleanup_free_ char *log = rig_log_since_serving(&r);
	char *freq = strstr(log, "FREQUENCY 200.00 Hz"), *run = strstr(log, "RUN forward at 200.00 Hz");
	EXPECT_MSG(freq && run && freq < run, "the drive must get the frequency, then run; its log:\n%s", log);

	/* the load monitor learns two plunges, then sees a broken bit and a jam */
	pump(sp, 150);
	plunge(&r, sp, "ok", 160);
	plunge(&r, sp, "ok", 160);
	st = spindle_status(sp);
	EXPECT_INT_EQ(st.load.plunges_learned, 2);
	EXPECT_NEAR(st.load.cut_rise_a, 2.5, 0.6);
	EXPECT(!saw_event(&rec, SPINDLE_EVENT_BROKEN_BIT) && !saw_event(&rec, SPINDLE_EVENT_JAM));
	plunge(&r, sp, "broken", 160);
	ev = wait_event(sp, &rec, SPINDLE_EVENT_BROKEN_BIT, 1000);
	EXPECT_MSG(ev, "a plunge at idle current must be a broken bit");
	if (ev)
		EXPECT(strstr(ev->text, "idle"));
	EXPECT(!saw_event(&rec, SPINDLE_EVENT_JAM));
	rig_set_control(&r, "cutting=1\ntool=jam\nfault=0\n");
	spindle_set_cutting(sp, true);
	ev = wait_event(sp, &rec, SPINDLE_EVENT_JAM, 2000);
	EXPECT_MSG(ev, "a current far above the learned cutting level must be a jam");
	if (ev)
		EXPECT(strstr(ev->text, "jam limit"));
	spindle_set_cutting(sp, false);
	rig_set_control(&r, "cutting=0\ntool=ok\nfault=0\n");

	/* a drive trip: FAULT with the drive's code, run command cleared */
	rig_set_control(&r, "cutting=0\ntool=ok\nfault=7\n");
	ev = wait_event(sp, &rec, SPINDLE_EVENT_FAULT, 3000);
	ASSERT(ev);
	rig_set_control(&r, "cutting=0\ntool=ok\nfault=0\n");
	EXPECT_INT_EQ(ev->code, strcmp(map, "wj200") ? 7 : 1); /* the WJ200 map reads only an alarm coil */
	pump(sp, 100);
	st = spindle_status(sp);
	EXPECT(!st.running);
	EXPECT_INT_EQ(st.fault_code, ev->code);
	free(log);
	log = rig_log_since_serving(&r);
	char *trip = strstr(log, "TRIP fault code 7");
	EXPECT_MSG(trip && strstr(trip, "STOP"), "after the trip the run command must be cleared; log:\n%s", log);
	EXPECT_OK(spindle_reset_fault(sp));
	for (int i = 0; i < 100 && spindle_status(sp).fault_code; i++)
		pump(sp, 20);
	EXPECT_INT_EQ(spindle_status(sp).fault_code, 0);

	/* the drive goes away: COMM_LOST; it comes back: stop first, COMM_RESTORED */
	ASSERT_OK(spindle_start(sp, TEST_RPM));
	ASSERT(wait_event(sp, &rec, SPINDLE_EVENT_AT_SPEED, 5000));
	kill_process(&r.server);
	ev = wait_event(sp, &rec, SPINDLE_EVENT_COMM_LOST, 5000);
	ASSERT(ev);
	EXPECT(!ev->status.comm_ok);
	pump(sp, 50);
	EXPECT_INT_EQ(spindle_start(sp, TEST_RPM), -ENOTCONN);
	rig_start_server(&r, "1000");
	ev = wait_event(sp, &rec, SPINDLE_EVENT_COMM_RESTORED, 8000);
	ASSERT(ev);
	free(log);
	log = rig_log_since_serving(&r);
	const vfd_map_t *m = vfd_map_builtin(map);
	vfd_write_t stop = m->stop.writes[m->stop.n - 1];
	char want[64];
	snprintf(want, sizeof want, "WRITE %s 0x%04X = %u", stop.ref.space == VFD_COIL ? "coil" : "hr", stop.ref.addr,
		 stop.value);
	char *first_write = strstr(log, "WRITE");
	EXPECT_MSG(first_write && !strncmp(first_write, want, strlen(want)),
		   "the first write on the new link must be the stop (%s); log:\n%s", want, log);

	/* start again, stop: STOPPED, and the drive's last command is a stop */
	ASSERT_OK(spindle_start(sp, TEST_RPM));
	ASSERT(wait_event(sp, &rec, SPINDLE_EVENT_AT_SPEED, 5000));
	ASSERT_OK(spindle_stop(sp));
	ASSERT(wait_event(sp, &rec, SPINDLE_EVENT_STOPPED, 5000));
	EXPECT(!spindle_status(sp).running);
	EXPECT(spindle_status(sp).output_hz < 0.5);
	free(log);
	log = rig_log_since_serving(&r);
	char *last_run = NULL, *p = log;
	while ((p = strstr(p, "RUN forward")))
		last_run = p++;
	EXPECT_MSG(last_run && strstr(last_run, "STOP"), "the drive must be told to stop; log:\n%s", log);
}

TEST(spindle_gs2_tcp) { drive_life("gs2", false); }
TEST(spindle_wj200_tcp) { drive_life("wj200", false); }
TEST(spindle_vfs11_tcp) { drive_life("vfs11", false); }
TEST(spindle_hy_gt_tcp) { drive_life("hy-gt", false); }
TEST(spindle_gs2_rtu) { drive_life("gs2", true); }
TEST(spindle_wj200_rtu) { drive_life("wj200", true); }
TEST(spindle_vfs11_rtu) { drive_life("vfs11", true); }
TEST(spindle_hy_gt_rtu) { drive_life("hy-gt", true); }

/* A drive that ramps too slowly: AT_SPEED_TIMEOUT, no AT_SPEED. Closing
 * the driver stops the spindle. */
TEST(spindle_at_speed_timeout_and_close_stops)
{
	if (access(PYTHON, X_OK))
		SKIP("needs /usr/bin/python3 with python3-pymodbus");
	_cleanup_(rig_stop) rig_t r;
	ASSERT(rig_start(&r, harness_tmpdir(), "gs2", false, "20"));
	spindle_config_t cfg;
	rig_config(&r, &cfg);
	set_ok(&cfg, "at_speed_timeout_ms", "400");
	recorder_t rec = { .n = 0 };
	spindle_t *sp = NULL;
	ASSERT_OK(spindle_open(&cfg, record, &rec, &sp));
	EXPECT_OK(spindle_start(sp, TEST_RPM));
	const spindle_event_t *ev = wait_event(sp, &rec, SPINDLE_EVENT_AT_SPEED_TIMEOUT, 5000);
	EXPECT(ev && strstr(ev->text, "not at speed"));
	EXPECT(!saw_event(&rec, SPINDLE_EVENT_AT_SPEED));
	EXPECT(ev && ev->status.output_hz < 190);
	spindle_close(sp);
	_cleanup_free_ char *log = rig_log_since_serving(&r);
	char *run = strstr(log, "RUN forward");
	EXPECT_MSG(run && strstr(run, "STOP"), "closing must stop the spindle; log:\n%s", log);
}

/* A drive that is not there at all: the open succeeds, the link is lost. */
TEST(spindle_no_drive_is_comm_lost)
{
	spindle_config_t cfg;
	char port[16];
	spindle_config_defaults(&cfg);
	snprintf(port, sizeof port, "%u", free_tcp_port());
	set_ok(&cfg, "driver", "modbus");
	set_ok(&cfg, "map", "hy-gt");
	set_ok(&cfg, "transport", "tcp");
	set_ok(&cfg, "host", "127.0.0.1");
	set_ok(&cfg, "port", port);
	set_ok(&cfg, "rpm_per_hz", "60");
	set_ok(&cfg, "max_hz", "400");
	set_ok(&cfg, "retries", "2");
	recorder_t rec = { .n = 0 };
	_cleanup_spindle_ spindle_t *sp = NULL;
	ASSERT_OK(spindle_open(&cfg, record, &rec, &sp));
	const spindle_event_t *ev = wait_event(sp, &rec, SPINDLE_EVENT_COMM_LOST, 5000);
	ASSERT(ev);
	EXPECT_INT_EQ(ev->code, ECONNREFUSED);
	EXPECT(strstr(ev->text, "hy-gt") && strstr(ev->text, "127.0.0.1"));
	EXPECT_INT_EQ(spindle_start(sp, 6000), -ENOTCONN);
	EXPECT_INT_EQ(spindle_start(sp, -5), -EINVAL);
}

/* An RS-485 adapter named by USB id that is not plugged in: the link is
 * lost with that reason, and looked up again on every reconnect. */
TEST(spindle_usb_device_not_plugged_in)
{
	spindle_config_t cfg;
	spindle_config_defaults(&cfg);
	set_ok(&cfg, "driver", "modbus");
	set_ok(&cfg, "map", "wj200");
	set_ok(&cfg, "device", "usb:dead:beef:NOPE");
	set_ok(&cfg, "rpm_per_hz", "60");
	set_ok(&cfg, "retries", "2");
	recorder_t rec = { .n = 0 };
	_cleanup_spindle_ spindle_t *sp = NULL;
	ASSERT_OK(spindle_open(&cfg, record, &rec, &sp));
	const spindle_event_t *ev = wait_event(sp, &rec, SPINDLE_EVENT_COMM_LOST, 5000);
	ASSERT(ev);
	EXPECT_INT_EQ(ev->code, ENODEV);
	EXPECT_MSG(strstr(ev->text, "no USB device dead:beef:NOPE is plugged in"), "%s", ev->text);
}

/* ------------------------------------------------------------ config errors */

TEST(spindle_config_rejects_bad_values_by_name)
{
	static const struct { const char *key, *value, *needle; } cases[] = {
		{ "driver", "vfd", "none or modbus" },
		{ "map", "hy", "gs2, wj200, vfs11, hy-gt or generic" },
		{ "transport", "udp", "rtu or tcp" },
		{ "baud", "fast", "whole number from 300" },
		{ "baud", "9600.5", "whole number" },
		{ "parity", "mark", "none, even or odd" },
		{ "data_bits", "9", "from 7 to 8" },
		{ "stop_bits", "3", "from 1 to 2" },
		{ "slave", "0", "from 1 to 247" },
		{ "slave", "248", "from 1 to 247" },
		{ "port", "70000", "from 1 to 65535" },
		{ "rpm_per_hz", "-60", "number from" },
		{ "max_hz", "nan", "number from" },
		{ "at_speed_tolerance", "200", "from 0.1 to 50" },
		{ "poll_hz", "0", "from 0.5 to 100" },
		{ "retries", "0", "from 1 to 20" },
		{ "load_monitor", "maybe", "on or off" },
		{ "broken_fraction", "1.5", "from 0.01 to 0.95" },
		{ "jam_samples", "0", "from 1 to 100" },
		{ "run_command", "hr:0x091B", "SPACE:ADDRESS=VALUE" },
		{ "run_command", "ir:5=1", "read-only" },
		{ "run_command", "coil:0=2", "0 or 1" },
		{ "run_command", "hr:1=1,hr:2=1,hr:3=1,hr:4=1,hr:5=1", "more than 4 writes" },
		{ "run_command", "hr:0x1000=70000", "no value 0..65535" },
		{ "frequency_register", "reg:5", "SPACE:ADDRESS" },
		{ "frequency_register", "hr:0x10000", "SPACE:ADDRESS" },
		{ "fault_mask", "0", "bit mask" },
		{ "register_write", "both", "single (FC 6) or multiple (FC 16)" },
		{ "device", "", "non-empty" },
		{ "device", "usb:1a86", "not VID:PID" },
		{ "device", "usb:1a86:xyz", "product id 'xyz'" },
		{ "colour", "red", "unknown key 'colour'" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(cases); i++) {
		spindle_config_t cfg;
		char err[256] = "";
		spindle_config_defaults(&cfg);
		int r = spindle_config_set(&cfg, cases[i].key, cases[i].value, err, sizeof err);
		EXPECT_MSG(r == -EINVAL, "%s = '%s' was accepted", cases[i].key, cases[i].value);
		EXPECT_MSG(strstr(err, cases[i].needle), "%s = '%s': message \"%s\" lacks \"%s\"", cases[i].key,
			   cases[i].value, err, cases[i].needle);
		if (strcmp(cases[i].key, "colour"))
			EXPECT_MSG(strstr(err, cases[i].key) && strstr(err, cases[i].value),
				   "message \"%s\" must name the key and the value", err);
	}
}

TEST(spindle_config_check_catches_inconsistent_keys)
{
	static const struct { const char *settings, *needle; } cases[] = {
		{ "driver=modbus", "needs map" },
		{ "driver=modbus map=gs2 rpm_per_hz=60", "needs device" },
		{ "driver=modbus map=gs2 transport=tcp rpm_per_hz=60", "needs host" },
		{ "driver=modbus map=gs2 device=/dev/ttyUSB0", "rpm_per_hz, or max_rpm and max_hz" },
		{ "driver=modbus map=gs2 device=/dev/ttyUSB0 rpm_per_hz=60 max_rpm=24000 max_hz=300", "disagrees" },
		{ "driver=modbus map=hy-gt device=/dev/ttyUSB0 rpm_per_hz=60", "set max_hz" },
		{ "driver=modbus map=vfs11 device=/dev/ttyUSB0 rpm_per_hz=60", "rated_current" },
		{ "driver=modbus map=gs2 device=/dev/ttyUSB0 rpm_per_hz=60 current_register=hr:5", "map = generic" },
		{ "driver=modbus map=gs2 device=/dev/ttyUSB0 rpm_per_hz=60 settle_ms=9000 at_speed_timeout_ms=5000",
		  "shorter than" },
		{ "driver=modbus map=generic device=/dev/ttyUSB0 rpm_per_hz=60", "needs run_command" },
		{ "driver=modbus map=generic device=/dev/ttyUSB0 rpm_per_hz=60 run_command=hr:1=1 stop_command=hr:1=0",
		  "frequency_register" },
		{ "driver=modbus map=generic device=/dev/ttyUSB0 rpm_per_hz=60 run_command=hr:1=1 stop_command=hr:1=0 "
		  "frequency_register=hr:2 output_hz_register=hr:3 output_hz_scale=10",
		  "frequency_scale and frequency_full_scale" },
		{ "driver=modbus map=generic device=/dev/ttyUSB0 rpm_per_hz=60 run_command=hr:1=1 stop_command=hr:1=0 "
		  "frequency_register=hr:2 frequency_scale=10 output_hz_register=coil:3 output_hz_scale=10",
		  "must be registers" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(cases); i++) {
		spindle_config_t cfg;
		char err[256] = "", buf[512];
		spindle_config_defaults(&cfg);
		snprintf(buf, sizeof buf, "%s", cases[i].settings);
		for (char *save, *kv = strtok_r(buf, " ", &save); kv; kv = strtok_r(NULL, " ", &save)) {
			char *eq = strchr(kv, '=');
			*eq = 0;
			set_ok(&cfg, kv, eq + 1);
		}
		int r = spindle_config_check(&cfg, err, sizeof err);
		EXPECT_MSG(r == -EINVAL, "'%s' passed the check", cases[i].settings);
		EXPECT_MSG(strstr(err, cases[i].needle), "'%s': message \"%s\" lacks \"%s\"", cases[i].settings, err,
			   cases[i].needle);
	}
	spindle_config_t cfg;
	spindle_config_defaults(&cfg);
	char err[256];
	EXPECT_OK(spindle_config_check(&cfg, err, sizeof err)); /* driver = none needs nothing */
}

/* The generic map, described in config like a GS2, drives the GS2 peer. */
TEST(spindle_generic_map_drives_a_gs2)
{
	if (access(PYTHON, X_OK))
		SKIP("needs /usr/bin/python3 with python3-pymodbus");
	_cleanup_(rig_stop) rig_t r;
	ASSERT(rig_start(&r, harness_tmpdir(), "gs2", false, "1000"));
	spindle_config_t cfg;
	rig_config(&r, &cfg);
	set_ok(&cfg, "map", "generic");
	set_ok(&cfg, "run_command", "hr:0x091C=0, hr:0x091B=1");
	set_ok(&cfg, "stop_command", "hr:0x091B=0");
	set_ok(&cfg, "reset_command", "hr:0x091E=1");
	set_ok(&cfg, "frequency_register", "hr:0x091A");
	set_ok(&cfg, "frequency_scale", "10");
	set_ok(&cfg, "output_hz_register", "hr:0x2103");
	set_ok(&cfg, "output_hz_scale", "10");
	set_ok(&cfg, "current_register", "hr:0x2104");
	set_ok(&cfg, "current_scale", "10");
	set_ok(&cfg, "fault_register", "hr:0x2100");
	char err[256];
	int r2 = spindle_config_check(&cfg, err, sizeof err);
	EXPECT_MSG(r2 == 0, "%s", err);
	recorder_t rec = { .n = 0 };
	_cleanup_spindle_ spindle_t *sp = NULL;
	ASSERT_OK(spindle_open(&cfg, record, &rec, &sp));
	ASSERT_OK(spindle_start(sp, 6000));
	const spindle_event_t *ev = wait_event(sp, &rec, SPINDLE_EVENT_AT_SPEED, 5000);
	ASSERT(ev);
	EXPECT_NEAR(ev->status.output_hz, 100, 2);
	rig_set_control(&r, "fault=3\n");
	ev = wait_event(sp, &rec, SPINDLE_EVENT_FAULT, 3000);
	EXPECT(ev && ev->code == 3);
}

/* ------------------------------------------------------------ pieces */

TEST(vfd_register_syntax)
{
	vfd_ref_t ref;
	EXPECT_OK(vfd_ref_parse(" hr:0x091B ", &ref));
	EXPECT_INT_EQ(ref.space, VFD_HOLDING);
	EXPECT_INT_EQ(ref.addr, 0x091B);
	EXPECT_OK(vfd_ref_parse("COIL:23", &ref));
	EXPECT_INT_EQ(ref.space, VFD_COIL);
	EXPECT_INT_EQ(ref.addr, 23);
	EXPECT(vfd_ref_parse("hr:", &ref) < 0);
	EXPECT(vfd_ref_parse("hr:-1", &ref) < 0);
	EXPECT(vfd_ref_parse("0x091B", &ref) < 0);
	vfd_sequence_t seq;
	char err[128];
	EXPECT_OK(vfd_sequence_parse("coil:1=0, coil:0=1", &seq, err, sizeof err));
	EXPECT_INT_EQ(seq.n, 2);
	EXPECT_INT_EQ(seq.writes[1].ref.addr, 0);
	EXPECT_INT_EQ(seq.writes[1].value, 1);
	char buf[32];
	EXPECT_STR_EQ(vfd_ref_format(seq.writes[0].ref, buf, sizeof buf), "coil:0x0001");
	/* the Huanyang GT's 0.01 % of maximum: 200 Hz of 400 is 5000 */
	const vfd_map_t *gt = vfd_map_builtin("HY-GT");
	ASSERT(gt);
	EXPECT_NEAR(vfd_scale_to_raw(gt->frequency_scale, 200, 400), 5000, 1e-9);
	EXPECT_NEAR(vfd_scale_from_raw(vfd_map_builtin("gs2")->output_hz_scale, 600, 0), 60, 1e-9);
	EXPECT(!vfd_map_builtin("hy"));
}

static spindle_load_verdict_t feed_plunge(spindle_load_t *l, double amps, int samples, char *why, size_t n)
{
	spindle_load_verdict_t v = spindle_load_set_cutting(l, true, why, n);
	for (int i = 0; i < samples && v == SPINDLE_LOAD_OK; i++)
		v = spindle_load_sample(l, amps, why, n);
	spindle_load_verdict_t end = spindle_load_set_cutting(l, false, why, n);
	return v != SPINDLE_LOAD_OK ? v : end;
}

TEST(spindle_load_model)
{
	spindle_load_config_t cfg;
	spindle_load_config_defaults(&cfg);
	spindle_load_t l;
	char why[160];
	spindle_load_init(&l, &cfg);
	for (int i = 0; i < 10; i++)
		EXPECT_INT_EQ(spindle_load_sample(&l, 1.0, why, sizeof why), SPINDLE_LOAD_OK);
	EXPECT(l.state.idle_known);
	EXPECT_NEAR(l.state.idle_a, 1.0, 1e-9);
	/* learning: three plunges rising 2 A */
	for (int i = 0; i < 3; i++)
		EXPECT_INT_EQ(feed_plunge(&l, 3.0, 5, why, sizeof why), SPINDLE_LOAD_OK);
	EXPECT_INT_EQ(l.state.plunges_learned, 3);
	EXPECT_NEAR(l.state.cut_rise_a, 2.0, 1e-9);
	/* a normal plunge, a little lighter: fine */
	EXPECT_INT_EQ(feed_plunge(&l, 2.2, 5, why, sizeof why), SPINDLE_LOAD_OK);
	/* at idle level: broken */
	EXPECT_INT_EQ(feed_plunge(&l, 1.1, 5, why, sizeof why), SPINDLE_LOAD_BROKEN_BIT);
	EXPECT(strstr(why, "idle"));
	/* jam limit = 1 + 4 × 2 = 9 A; one spike is not a jam, two samples are */
	EXPECT_INT_EQ(spindle_load_sample(&l, 12, why, sizeof why), SPINDLE_LOAD_OK);
	EXPECT_INT_EQ(spindle_load_sample(&l, 1, why, sizeof why), SPINDLE_LOAD_OK);
	EXPECT_INT_EQ(feed_plunge(&l, 9.5, 5, why, sizeof why), SPINDLE_LOAD_JAM);
	EXPECT_NEAR(l.state.jam_limit_a, 9.0, 0.2);
	/* a bit broken from the first plunge is not learned as normal */
	spindle_load_init(&l, &cfg);
	for (int i = 0; i < 5; i++)
		spindle_load_sample(&l, 1.0, why, sizeof why);
	EXPECT_INT_EQ(feed_plunge(&l, 1.02, 5, why, sizeof why), SPINDLE_LOAD_BROKEN_BIT);
	EXPECT_INT_EQ(l.state.plunges_learned, 0);
	/* a fixed jam limit applies before anything is learned */
	cfg.jam_current = 5;
	spindle_load_init(&l, &cfg);
	spindle_load_sample(&l, 1.0, why, sizeof why);
	EXPECT_INT_EQ(feed_plunge(&l, 6, 3, why, sizeof why), SPINDLE_LOAD_JAM);
	/* disabled: never a verdict */
	cfg.enabled = false;
	spindle_load_init(&l, &cfg);
	spindle_load_sample(&l, 1.0, why, sizeof why);
	EXPECT_INT_EQ(feed_plunge(&l, 100, 5, why, sizeof why), SPINDLE_LOAD_OK);
}
