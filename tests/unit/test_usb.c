/*
 * test_usb.c — USB discovery: VID:PID[:SERIAL] parsing, the device → tty
 * mapping and listing on a fake sysfs tree built here (a usb-serial
 * adapter, a cdc_acm board, two identical adapters, a hub, an interface
 * without a tty), `pitmill devices` on that tree and on this machine, and
 * libusb discovery and hotplug where there may be no USB at all.
 */
#include "common/macro.h"
#include "drivers/usb.h"
#include "tests/harness.h"

#include <jansson.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

/* ------------------------------------------------------------ fake sysfs */

static void mkdirs(const char *path)
{
	char buf[512];
	snprintf(buf, sizeof buf, "%s", path);
	for (char *p = buf + 1; *p; p++)
		if (*p == '/') {
			*p = 0;
			mkdir(buf, 0755);
			*p = '/';
		}
	mkdir(buf, 0755);
}

static void put(const char *root, const char *rel, const char *text)
{
	char path[512];
	snprintf(path, sizeof path, "%s/%s", root, rel);
	char *slash = strrchr(path, '/');
	*slash = 0;
	mkdirs(path);
	*slash = '/';
	FILE *f = fopen(path, "w");
	if (f) {
		fprintf(f, "%s\n", text);
		fclose(f);
	}
}

static void dir(const char *root, const char *rel)
{
	char path[512];
	snprintf(path, sizeof path, "%s/%s", root, rel);
	mkdirs(path);
}

/* A device directory like the kernel's, under devices/ with the
 * bus/usb/devices entry a symlink to it, as on a real system. */
static void device(const char *root, const char *name, const char *vid, const char *pid, const char *cls,
		   const char *serial, const char *product, int devnum)
{
	char rel[256], link[512], target[256], num[16];
	snprintf(rel, sizeof rel, "devices/pci0000:00/usb/%s/idVendor", name);
	put(root, rel, vid);
	snprintf(rel, sizeof rel, "devices/pci0000:00/usb/%s/idProduct", name);
	put(root, rel, pid);
	snprintf(rel, sizeof rel, "devices/pci0000:00/usb/%s/bDeviceClass", name);
	put(root, rel, cls);
	snprintf(rel, sizeof rel, "devices/pci0000:00/usb/%s/busnum", name);
	put(root, rel, name[0] == '2' ? "2" : "1");
	snprintf(rel, sizeof rel, "devices/pci0000:00/usb/%s/devnum", name);
	snprintf(num, sizeof num, "%d", devnum);
	put(root, rel, num);
	if (serial) {
		snprintf(rel, sizeof rel, "devices/pci0000:00/usb/%s/serial", name);
		put(root, rel, serial);
	}
	if (product) {
		snprintf(rel, sizeof rel, "devices/pci0000:00/usb/%s/product", name);
		put(root, rel, product);
	}
	dir(root, "bus/usb/devices");
	snprintf(link, sizeof link, "%s/bus/usb/devices/%s", root, name);
	snprintf(target, sizeof target, "../../../devices/pci0000:00/usb/%s", name);
	EXPECT(symlink(target, link) == 0);
}

static const char *fake_sysfs(void)
{
	static char root[300];
	snprintf(root, sizeof root, "%s/sys", harness_tmpdir());
	/* a CH340 usb-serial adapter on 1-1.4: the tty sits in the interface */
	device(root, "1-1.4", "1a86", "7523", "ff", NULL, "USB Serial", 5);
	dir(root, "bus/usb/devices/1-1.4:1.0/ttyUSB3");
	/* an Arduino (cdc_acm) on 2-3: tty/ttyACM0, after a data interface without one */
	device(root, "2-3", "2341", "0043", "02", "75735303231351F0C1E1", "Arduino Uno", 7);
	dir(root, "bus/usb/devices/2-3:1.1");
	dir(root, "bus/usb/devices/2-3:1.0/tty/ttyACM0");
	/* two identical FTDI adapters, told apart by serial */
	device(root, "1-1.2", "0403", "6001", "00", "A50285BI", "FT232R USB UART", 3);
	dir(root, "bus/usb/devices/1-1.2:1.0/ttyUSB0");
	device(root, "1-1.3", "0403", "6001", "00", "A6008isP", "FT232R USB UART", 4);
	dir(root, "bus/usb/devices/1-1.3:1.0/ttyUSB1");
	/* a hub (not a candidate) and a root hub */
	device(root, "1-1", "05e3", "0610", "09", NULL, "USB2.0 Hub", 2);
	device(root, "usb1", "1d6b", "0002", "09", NULL, "xHCI Host Controller", 1);
	/* a keyboard: no tty */
	device(root, "1-1.1", "046d", "c31c", "00", NULL, "USB Keyboard", 6);
	dir(root, "bus/usb/devices/1-1.1:1.0/input");
	return root;
}

/* ------------------------------------------------------------ tests */

TEST(usb_match_parsing)
{
	usb_match_t m;
	char err[256];
	EXPECT_OK(usb_match_parse("1a86:7523", &m, err, sizeof err));
	EXPECT_INT_EQ(m.vid, 0x1a86);
	EXPECT_INT_EQ(m.pid, 0x7523);
	EXPECT_STR_EQ(m.serial, "");
	EXPECT_OK(usb_match_parse("0403:6001:A50285BI", &m, err, sizeof err));
	EXPECT_INT_EQ(m.vid, 0x0403);
	EXPECT_STR_EQ(m.serial, "A50285BI");
	EXPECT_OK(usb_match_parse("2341:43", &m, err, sizeof err));
	EXPECT_INT_EQ(m.pid, 0x43);
	static const struct { const char *text, *needle; } bad[] = {
		{ "1a86", "not VID:PID" },
		{ "", "not VID:PID" },
		{ "xyz1:7523", "vendor id 'xyz1'" },
		{ "12345:7523", "vendor id '12345'" },
		{ ":7523", "vendor id ''" },
		{ "1a86:", "product id ''" },
		{ "1a86:75g3", "product id '75g3'" },
		{ "1a86:7523:", "serial" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(bad); i++) {
		err[0] = 0;
		EXPECT_MSG(usb_match_parse(bad[i].text, &m, err, sizeof err) == -EINVAL, "'%s' was accepted", bad[i].text);
		EXPECT_MSG(strstr(err, bad[i].needle), "'%s': message \"%s\" lacks \"%s\"", bad[i].text, err, bad[i].needle);
	}
}

TEST(usb_tty_mapping_on_fake_sysfs)
{
	const char *root = fake_sysfs();
	char tty[64];
	EXPECT_OK(usb_tty_of(root, "1-1.4", tty, sizeof tty));
	EXPECT_STR_EQ(tty, "/dev/ttyUSB3");
	EXPECT_OK(usb_tty_of(root, "2-3", tty, sizeof tty));
	EXPECT_STR_EQ(tty, "/dev/ttyACM0");
	EXPECT_INT_EQ(usb_tty_of(root, "1-1.1", tty, sizeof tty), -ENOENT);
	EXPECT_INT_EQ(usb_tty_of(root, "1-1", tty, sizeof tty), -ENOENT);
	/* "1-1" must not pick up 1-1.4's interfaces by prefix */
	EXPECT_INT_EQ(usb_tty_of(root, "1-1.", tty, sizeof tty), -ENOENT);
}

TEST(usb_list_and_find_on_fake_sysfs)
{
	const char *root = fake_sysfs();
	usb_device_info_t *devs = NULL;
	size_t n = 0;
	ASSERT_OK(usb_list_sysfs(root, NULL, &devs, &n));
	EXPECT_INT_EQ(n, 5); /* hubs left out */
	bool saw_arduino = false;
	for (size_t i = 0; i < n; i++) {
		EXPECT(strcmp(devs[i].sysname, "1-1") && strcmp(devs[i].sysname, "usb1"));
		if (!strcmp(devs[i].sysname, "2-3")) {
			saw_arduino = true;
			EXPECT_INT_EQ(devs[i].vid, 0x2341);
			EXPECT_INT_EQ(devs[i].bus, 2);
			EXPECT_INT_EQ(devs[i].address, 7);
			EXPECT_STR_EQ(devs[i].serial, "75735303231351F0C1E1");
			EXPECT_STR_EQ(devs[i].product, "Arduino Uno");
			EXPECT_STR_EQ(devs[i].tty, "/dev/ttyACM0");
		}
	}
	EXPECT(saw_arduino);
	free(devs);

	usb_match_t m;
	char err[256], tty[64];
	ASSERT_OK(usb_match_parse("1a86:7523", &m, err, sizeof err));
	EXPECT_OK(usb_find_tty(root, true, &m, tty, sizeof tty, err, sizeof err));
	EXPECT_STR_EQ(tty, "/dev/ttyUSB3");
	ASSERT_OK(usb_match_parse("0403:6001", &m, err, sizeof err));
	EXPECT_INT_EQ(usb_find_tty(root, true, &m, tty, sizeof tty, err, sizeof err), -ENOTUNIQ);
	EXPECT(strstr(err, "2 USB devices match 0403:6001") && strstr(err, "serial"));
	ASSERT_OK(usb_match_parse("0403:6001:A6008isP", &m, err, sizeof err));
	EXPECT_OK(usb_find_tty(root, true, &m, tty, sizeof tty, err, sizeof err));
	EXPECT_STR_EQ(tty, "/dev/ttyUSB1");
	ASSERT_OK(usb_match_parse("0403:6001:NOPE", &m, err, sizeof err));
	EXPECT_INT_EQ(usb_find_tty(root, true, &m, tty, sizeof tty, err, sizeof err), -ENOENT);
	EXPECT(strstr(err, "no USB device 0403:6001:NOPE"));
	ASSERT_OK(usb_match_parse("046d:c31c", &m, err, sizeof err));
	EXPECT_INT_EQ(usb_find_tty(root, true, &m, tty, sizeof tty, err, sizeof err), -ENOENT);
	EXPECT(strstr(err, "has no tty"));

	/* an empty or missing tree is "no devices", not an error */
	char empty[300];
	snprintf(empty, sizeof empty, "%s/nothing", harness_tmpdir());
	EXPECT_OK(usb_list_sysfs(empty, NULL, &devs, &n));
	EXPECT_INT_EQ(n, 0);
	EXPECT(devs == NULL);
}

/* Runs `pitmill devices ARGS`, returns its exit status and output. */
static int run_devices(const char *args, char *out, size_t outsz)
{
	char cmd[1024];
	snprintf(cmd, sizeof cmd, "%s/pitmill devices %s 2>&1", harness_build_dir(), args);
	FILE *p = popen(cmd, "r");
	if (!p)
		return -1;
	size_t n = fread(out, 1, outsz - 1, p);
	out[n] = 0;
	int status = pclose(p);
	return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(usb_pitmill_devices_command)
{
	const char *root = fake_sysfs();
	char args[512], out[8192];
	snprintf(args, sizeof args, "--sysfs %s", root);
	EXPECT_INT_EQ(run_devices(args, out, sizeof out), 0);
	EXPECT_MSG(strstr(out, "2341:0043") && strstr(out, "/dev/ttyACM0") && strstr(out, "Arduino Uno"), "%s", out);
	EXPECT_MSG(!strstr(out, "05e3:0610"), "hubs are no candidates:\n%s", out);

	snprintf(args, sizeof args, "--sysfs %s --json --match 0403:6001:A50285BI", root);
	EXPECT_INT_EQ(run_devices(args, out, sizeof out), 0);
	json_error_t jerr;
	json_t *list = json_loads(out, 0, &jerr);
	EXPECT_MSG(json_is_array(list) && json_array_size(list) == 1, "%s", out);
	json_t *d = json_array_get(list, 0);
	EXPECT_STR_EQ(json_string_value(json_object_get(d, "tty")), "/dev/ttyUSB0");
	EXPECT_STR_EQ(json_string_value(json_object_get(d, "vid")), "0403");
	EXPECT_STR_EQ(json_string_value(json_object_get(d, "serial")), "A50285BI");
	json_decref(list);

	EXPECT_INT_EQ(run_devices("--match 1a86", out, sizeof out), 2);
	EXPECT_MSG(strstr(out, "not VID:PID"), "%s", out);
	EXPECT_INT_EQ(run_devices("extra", out, sizeof out), 2);

	/* this machine, through libusb: a list or "none", never a failure */
	EXPECT_INT_EQ(run_devices("", out, sizeof out), 0);
	if (access("/dev/bus/usb", F_OK))
		EXPECT_MSG(strstr(out, "no USB devices found"), "without /dev/bus/usb: %s", out);
	EXPECT_INT_EQ(run_devices("--json", out, sizeof out), 0);
	list = json_loads(out, 0, &jerr);
	EXPECT_MSG(json_is_array(list), "%s", out);
	json_decref(list);
}

/* A device's strings are its own: a long UTF-8 product name (cut to the
 * field's size) and bytes that are not UTF-8 at all must not drop the
 * device from the JSON list. */
TEST(usb_devices_with_odd_strings_are_all_listed)
{
	char root[300], product[400] = "", args[512], out[16384];
	snprintf(root, sizeof root, "%s/odd", harness_tmpdir());
	for (int i = 0; i < 60; i++)
		strcat(product, "\xe4\xb8\xb2\xe5\x8f\xa3"); /* 串口 */
	device(root, "1-2", "1a86", "7523", "ff", NULL, product, 5);
	dir(root, "bus/usb/devices/1-2:1.0/ttyUSB5");
	device(root, "1-3", "0403", "6001", "00", "\xff\xfe", "Bad\xc3(", 6);
	dir(root, "bus/usb/devices/1-3:1.0/ttyUSB6");
	snprintf(args, sizeof args, "--sysfs %s --json", root);
	EXPECT_INT_EQ(run_devices(args, out, sizeof out), 0);
	json_error_t jerr;
	json_t *list = json_loads(out, 0, &jerr);
	EXPECT_MSG(json_is_array(list) && json_array_size(list) == 2, "both devices listed:\n%s", out);
	for (size_t i = 0; i < json_array_size(list); i++) {
		const char *p = json_string_value(json_object_get(json_array_get(list, i), "product"));
		EXPECT_MSG(p && (!strncmp(p, "\xe4\xb8\xb2", 3) || !strcmp(p, "Bad?(")), "product %s", p ? p : "(none)");
	}
	json_decref(list);
}

TEST(usb_discovery_without_devices_is_empty)
{
	usb_device_info_t *devs = NULL;
	size_t n = 99;
	ASSERT_OK(usb_list(NULL, NULL, &devs, &n));
	if (access("/dev/bus/usb", F_OK)) {
		EXPECT_INT_EQ(n, 0);
		EXPECT(devs == NULL);
	}
	for (size_t i = 0; i < n; i++)
		EXPECT(devs[i].sysname[0] && devs[i].vid);
	free(devs);
}

TEST(usb_hotplug_presence)
{
	usb_presence_t p = { .n = 0 };
	usb_match_t m;
	char err[128];
	ASSERT_OK(usb_match_parse("0403:6001:A50285BI", &m, err, sizeof err));
	usb_device_info_t ours = { .sysname = "1-1.2", .vid = 0x0403, .pid = 0x6001, .serial = "A50285BI",
				   .tty = "/dev/ttyUSB0" };
	usb_device_info_t twin = ours, other = { .sysname = "1-1.4", .vid = 0x1a86, .pid = 0x7523 }, gone;
	snprintf(twin.sysname, sizeof twin.sysname, "1-1.3");
	snprintf(twin.serial, sizeof twin.serial, "A6008isP");
	EXPECT_INT_EQ(usb_presence_arrived(&p, &m, &other), 0);
	EXPECT_INT_EQ(usb_presence_arrived(&p, &m, &twin), 0);  /* same VID:PID, other serial */
	EXPECT_INT_EQ(usb_presence_arrived(&p, &m, &ours), 1);
	EXPECT_INT_EQ(usb_presence_arrived(&p, &m, &ours), 0);  /* enumerated, then announced */
	EXPECT(!usb_presence_left(&p, "1-1.3", &gone));
	/* it leaves: what it arrived with comes back, though sysfs has forgotten it */
	EXPECT(usb_presence_left(&p, "1-1.2", &gone));
	EXPECT_STR_EQ(gone.serial, "A50285BI");
	EXPECT_STR_EQ(gone.tty, "/dev/ttyUSB0");
	EXPECT(!usb_presence_left(&p, "1-1.2", &gone));
	/* plugged back in, maybe with another tty */
	snprintf(ours.tty, sizeof ours.tty, "/dev/ttyUSB2");
	EXPECT_INT_EQ(usb_presence_arrived(&p, &m, &ours), 1);
	EXPECT_INT_EQ(usb_presence_arrived(&p, NULL, &other), 1); /* no match: any device */
	EXPECT_INT_EQ(p.n, 2);
	usb_presence_done(&p);
	EXPECT_INT_EQ(p.n, 0);
}

static void count_event(void *userdata, const usb_event_t *ev)
{
	(*(int *)userdata)++;
}

TEST(usb_hotplug_monitor_opens_or_says_why_not)
{
	int events = 0;
	usb_match_t m;
	char err[128];
	ASSERT_OK(usb_match_parse("dead:beef", &m, err, sizeof err)); /* matches nothing here */
	usb_monitor_t *mon = NULL;
	int r = usb_monitor_open(NULL, &m, count_event, &events, &mon);
	if (r == -ENODEV || r == -EOPNOTSUPP) {
		EXPECT(!mon);
		SKIP(r == -ENODEV ? "this machine has no USB (libusb cannot start): hotplug reports -ENODEV"
				  : "libusb has no hotplug support here: -EOPNOTSUPP");
	}
	ASSERT_OK(r);
	struct pollfd p = { .fd = usb_monitor_fd(mon), .events = POLLIN };
	if (poll(&p, 1, 200) > 0)
		usb_monitor_dispatch(mon);
	EXPECT_INT_EQ(events, 0);
	usb_monitor_close(mon);
}
