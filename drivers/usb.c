/*
 * usb.c — USB discovery, the device → tty mapping through sysfs, and
 * hotplug, as described in usb.h.
 *
 * Two ways to list devices produce the same usb_device_info_t: libusb (the
 * normal one; it sees exactly the devices usbfs offers) and a walk over
 * sysfs's bus/usb/devices (for a fake tree in tests and for containers
 * where libusb cannot start). Either way the strings and the tty come from
 * sysfs, because reading them from the device would need it opened, and
 * the daemon's user may not be allowed to open a device it only wants the
 * tty of.
 */
#include "drivers/usb.h"

#include "common/fileio.h"
#include "common/log.h"
#include "drivers/event_queue.h"

#include <ctype.h>
#include <dirent.h>
#include <libusb.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define USB_CLASS_HUB 0x09

static const char *root_or_default(const char *sysfs_root)
{
	return sysfs_root && *sysfs_root ? sysfs_root : "/sys";
}

/* ------------------------------------------------------------ matching */

static int parse_hex16(const char *s, size_t n, uint16_t *ret)
{
	if (n == 0 || n > 4)
		return -EINVAL;
	unsigned v = 0;
	for (size_t i = 0; i < n; i++) {
		if (!isxdigit((unsigned char)s[i]))
			return -EINVAL;
		v = v * 16 + (unsigned)(isdigit((unsigned char)s[i]) ? s[i] - '0' : tolower((unsigned char)s[i]) - 'a' + 10);
	}
	*ret = (uint16_t)v;
	return 0;
}

int usb_match_parse(const char *text, usb_match_t *m, char *err, size_t errsz)
{
	usb_match_t out = { .vid = 0 };
	const char *colon = strchr(text, ':');
	if (!colon) {
		snprintf(err, errsz, "'%s' is not VID:PID[:SERIAL] (e.g. 1a86:7523, as `pitmill devices` shows)", text);
		return -EINVAL;
	}
	const char *pid = colon + 1, *colon2 = strchr(pid, ':');
	size_t pid_len = colon2 ? (size_t)(colon2 - pid) : strlen(pid);
	if (parse_hex16(text, (size_t)(colon - text), &out.vid) < 0) {
		snprintf(err, errsz, "'%s': vendor id '%.*s' is not 1 to 4 hex digits", text, (int)(colon - text), text);
		return -EINVAL;
	}
	if (parse_hex16(pid, pid_len, &out.pid) < 0) {
		snprintf(err, errsz, "'%s': product id '%.*s' is not 1 to 4 hex digits", text, (int)pid_len, pid);
		return -EINVAL;
	}
	if (colon2) {
		const char *serial = colon2 + 1;
		if (!*serial || strlen(serial) >= sizeof out.serial) {
			snprintf(err, errsz, "'%s': the serial after the second ':' must be 1 to %zu characters", text,
				 sizeof out.serial - 1);
			return -EINVAL;
		}
		strcpy(out.serial, serial);
	}
	*m = out;
	return 0;
}

bool usb_match_device(const usb_match_t *m, const usb_device_info_t *d)
{
	return !m || (m->vid == d->vid && m->pid == d->pid && (!m->serial[0] || !strcmp(m->serial, d->serial)));
}

/* ------------------------------------------------------------ sysfs */

/* The length of the valid UTF-8 sequence at s (at most `left` bytes), or 0. */
static size_t utf8_sequence(const unsigned char *s, size_t left)
{
	size_t n = s[0] < 0x80 ? 1 : (s[0] & 0xe0) == 0xc0 ? 2 : (s[0] & 0xf0) == 0xe0 ? 3 : (s[0] & 0xf8) == 0xf0 ? 4 : 0;
	if (n == 0 || n > left || (n == 2 && s[0] < 0xc2))
		return 0;
	for (size_t i = 1; i < n; i++)
		if ((s[i] & 0xc0) != 0x80)
			return 0;
	return n;
}

/* Copies text into buf as valid UTF-8: a device's strings are its own and
 * may be anything, yet they go into JSON. A byte that starts no valid
 * sequence becomes '?', and a character that does not fit is left out
 * whole, never cut. */
static void copy_utf8(char *buf, size_t size, const char *text)
{
	size_t o = 0;
	for (const unsigned char *s = (const unsigned char *)text; *s;) {
		size_t n = utf8_sequence(s, strlen((const char *)s));
		if (o + MAX(n, (size_t)1) >= size)
			break;
		if (n == 0) {
			buf[o++] = '?';
			s++;
		} else {
			memcpy(buf + o, s, n);
			o += n;
			s += n;
		}
	}
	buf[o] = 0;
}

/* Reads one attribute of a device into buf, newline stripped; "" if absent. */
static void read_attr(const char *root, const char *sysname, const char *attr, char *buf, size_t size)
{
	char path[512];
	_cleanup_free_ char *text = NULL;
	size_t len;
	buf[0] = 0;
	snprintf(path, sizeof path, "%s/bus/usb/devices/%s/%s", root, sysname, attr);
	if (read_file_full(path, 4096, &text, &len) < 0)
		return;
	text[strcspn(text, "\n")] = 0;
	copy_utf8(buf, size, text);
}

static bool is_tty_name(const char *name)
{
	return !strncmp(name, "ttyUSB", 6) || !strncmp(name, "ttyACM", 6);
}

/* The first tty entry in `dir`, into tty as "/dev/NAME". */
static bool tty_in_dir(const char *dir, char *tty, size_t ttysz)
{
	DIR *d = opendir(dir);
	if (!d)
		return false;
	bool found = false;
	for (struct dirent *e; !found && (e = readdir(d));)
		if (is_tty_name(e->d_name)) {
			snprintf(tty, ttysz, "/dev/%s", e->d_name);
			found = true;
		}
	closedir(d);
	return found;
}

static int compare_names(const void *a, const void *b)
{
	return strcmp(*(char *const *)a, *(char *const *)b);
}

int usb_tty_of(const char *sysfs_root, const char *sysname, char *tty, size_t ttysz)
{
	const char *root = root_or_default(sysfs_root);
	char devices[512];
	snprintf(devices, sizeof devices, "%s/bus/usb/devices", root);
	DIR *d = opendir(devices);
	if (!d)
		return -ENOENT;
	/* the device's interfaces, "<sysname>:<config>.<interface>", in order */
	char *names[64];
	size_t n = 0, prefix = strlen(sysname);
	for (struct dirent *e; n < ARRAY_SIZE(names) && (e = readdir(d));)
		if (!strncmp(e->d_name, sysname, prefix) && e->d_name[prefix] == ':')
			names[n++] = strdup(e->d_name);
	closedir(d);
	qsort(names, n, sizeof names[0], compare_names);
	bool found = false;
	for (size_t i = 0; i < n; i++) {
		char dir[700];
		if (!found && names[i]) {
			snprintf(dir, sizeof dir, "%s/%s", devices, names[i]);
			found = tty_in_dir(dir, tty, ttysz); /* usb-serial: <iface>/ttyUSB0 */
			snprintf(dir, sizeof dir, "%s/%s/tty", devices, names[i]);
			found = found || tty_in_dir(dir, tty, ttysz); /* cdc_acm: <iface>/tty/ttyACM0 */
		}
		free(names[i]);
	}
	return found ? 0 : -ENOENT;
}

/* Strings and tty of a device whose sysname, ids and address are known. */
static void fill_from_sysfs(const char *root, usb_device_info_t *d)
{
	read_attr(root, d->sysname, "serial", d->serial, sizeof d->serial);
	read_attr(root, d->sysname, "manufacturer", d->manufacturer, sizeof d->manufacturer);
	read_attr(root, d->sysname, "product", d->product, sizeof d->product);
	if (usb_tty_of(root, d->sysname, d->tty, sizeof d->tty) < 0)
		d->tty[0] = 0;
}

/* A growing array of devices (the same shape as a presence set). */
typedef usb_presence_t device_list_t;

static int list_add(device_list_t *l, const usb_device_info_t *d)
{
	if (l->n == l->cap) {
		size_t cap = l->cap ? 2 * l->cap : 8;
		usb_device_info_t *v = realloc(l->v, cap * sizeof *v);
		if (!v)
			return -ENOMEM;
		l->v = v;
		l->cap = cap;
	}
	l->v[l->n++] = *d;
	return 0;
}

static int compare_devices(const void *a, const void *b)
{
	return strcmp(((const usb_device_info_t *)a)->sysname, ((const usb_device_info_t *)b)->sysname);
}

static int list_finish(device_list_t *l, usb_device_info_t **ret, size_t *n)
{
	if (l->n)
		qsort(l->v, l->n, sizeof *l->v, compare_devices);
	*ret = l->n ? l->v : NULL;
	if (!l->n)
		free(l->v);
	*n = l->n;
	return 0;
}

/* "1-1.4" (a device), not "usb1" (a root hub) nor "1-1.4:1.0" (an interface). */
static bool is_device_name(const char *name)
{
	return isdigit((unsigned char)name[0]) && strchr(name, '-') && !strchr(name, ':');
}

int usb_list_sysfs(const char *sysfs_root, const usb_match_t *match, usb_device_info_t **ret, size_t *n)
{
	const char *root = root_or_default(sysfs_root);
	char devices[512];
	snprintf(devices, sizeof devices, "%s/bus/usb/devices", root);
	device_list_t l = { .n = 0 };
	DIR *dir = opendir(devices);
	if (!dir)
		return list_finish(&l, ret, n); /* no USB: no devices */
	int r = 0;
	for (struct dirent *e; r == 0 && (e = readdir(dir));) {
		usb_device_info_t d = { .vid = 0 };
		char vid[8], pid[8], cls[8], num[16];
		if (!is_device_name(e->d_name) || strlen(e->d_name) >= sizeof d.sysname)
			continue;
		memcpy(d.sysname, e->d_name, strlen(e->d_name) + 1);
		read_attr(root, d.sysname, "idVendor", vid, sizeof vid);
		read_attr(root, d.sysname, "idProduct", pid, sizeof pid);
		read_attr(root, d.sysname, "bDeviceClass", cls, sizeof cls);
		if (parse_hex16(vid, strlen(vid), &d.vid) < 0 || parse_hex16(pid, strlen(pid), &d.pid) < 0 ||
		    strtoul(cls, NULL, 16) == USB_CLASS_HUB)
			continue;
		read_attr(root, d.sysname, "busnum", num, sizeof num);
		d.bus = (unsigned)strtoul(num, NULL, 10);
		read_attr(root, d.sysname, "devnum", num, sizeof num);
		d.address = (unsigned)strtoul(num, NULL, 10);
		fill_from_sysfs(root, &d);
		if (usb_match_device(match, &d))
			r = list_add(&l, &d);
	}
	closedir(dir);
	if (r < 0) {
		free(l.v);
		return r;
	}
	return list_finish(&l, ret, n);
}

/* ------------------------------------------------------------ libusb */

/* The sysfs name of a libusb device: bus-port.port..., from its port path. */
static void info_from_libusb(libusb_device *dev, usb_device_info_t *d)
{
	uint8_t ports[8];
	int n = libusb_get_port_numbers(dev, ports, (int)sizeof ports);
	struct libusb_device_descriptor desc;
	*d = (usb_device_info_t){ .bus = libusb_get_bus_number(dev), .address = libusb_get_device_address(dev) };
	if (libusb_get_device_descriptor(dev, &desc) == 0) {
		d->vid = desc.idVendor;
		d->pid = desc.idProduct;
	}
	int len = snprintf(d->sysname, sizeof d->sysname, n > 0 ? "%u-" : "usb%u", d->bus);
	for (int i = 0; i < n && len < (int)sizeof d->sysname; i++)
		len += snprintf(d->sysname + len, sizeof d->sysname - (size_t)len, i ? ".%u" : "%u", ports[i]);
}

static bool libusb_is_hub(libusb_device *dev)
{
	struct libusb_device_descriptor desc;
	return libusb_get_device_descriptor(dev, &desc) == 0 && desc.bDeviceClass == LIBUSB_CLASS_HUB;
}

int usb_list(const char *sysfs_root, const usb_match_t *match, usb_device_info_t **ret, size_t *n)
{
	const char *root = root_or_default(sysfs_root);
	device_list_t l = { .n = 0 };
	libusb_context *ctx = NULL;
	int r = libusb_init(&ctx);
	if (r < 0) {
		log_debug("usb: libusb cannot start (%s): no USB devices", libusb_strerror(r));
		return list_finish(&l, ret, n);
	}
	libusb_device **devs = NULL;
	ssize_t count = libusb_get_device_list(ctx, &devs);
	r = 0;
	for (ssize_t i = 0; r == 0 && i < count; i++) {
		usb_device_info_t d;
		if (libusb_is_hub(devs[i]))
			continue;
		info_from_libusb(devs[i], &d);
		fill_from_sysfs(root, &d);
		if (usb_match_device(match, &d))
			r = list_add(&l, &d);
	}
	if (count >= 0)
		libusb_free_device_list(devs, 1);
	libusb_exit(ctx);
	if (r < 0) {
		free(l.v);
		return r;
	}
	return list_finish(&l, ret, n);
}

int usb_find_tty(const char *sysfs_root, bool from_sysfs, const usb_match_t *m, char *tty, size_t ttysz,
		 char *err, size_t errsz)
{
	_cleanup_free_ usb_device_info_t *devs = NULL;
	size_t n = 0, with_tty = 0, found = 0;
	int r = (from_sysfs ? usb_list_sysfs : usb_list)(sysfs_root, m, &devs, &n);
	if (r < 0)
		return r;
	for (size_t i = 0; i < n; i++)
		if (devs[i].tty[0]) {
			with_tty++;
			found = i;
		}
	char what[160];
	snprintf(what, sizeof what, "%04x:%04x%s%s", m->vid, m->pid, m->serial[0] ? ":" : "", m->serial);
	if (with_tty == 0) {
		snprintf(err, errsz, n ? "USB device %s has no tty (is its serial driver loaded?)"
				       : "no USB device %s is plugged in (`pitmill devices` lists what is)", what);
		return -ENOENT;
	}
	if (with_tty > 1) {
		snprintf(err, errsz, "%zu USB devices match %s; add the serial (VID:PID:SERIAL) to pick one", with_tty, what);
		return -ENOTUNIQ;
	}
	snprintf(tty, ttysz, "%s", devs[found].tty);
	return 0;
}

/* ------------------------------------------------------------ hotplug */

int usb_presence_arrived(usb_presence_t *p, const usb_match_t *m, const usb_device_info_t *d)
{
	if (!usb_match_device(m, d))
		return 0;
	for (size_t i = 0; i < p->n; i++)
		if (!strcmp(p->v[i].sysname, d->sysname))
			return 0; /* enumerated and announced both: once is enough */
	int r = list_add(p, d);
	return r < 0 ? r : 1;
}

bool usb_presence_left(usb_presence_t *p, const char *sysname, usb_device_info_t *ret)
{
	for (size_t i = 0; i < p->n; i++)
		if (!strcmp(p->v[i].sysname, sysname)) {
			*ret = p->v[i];
			p->v[i] = p->v[--p->n];
			return true;
		}
	return false;
}

void usb_presence_done(usb_presence_t *p)
{
	free(p->v);
	*p = (usb_presence_t){ .n = 0 };
}

struct usb_monitor {
	libusb_context *ctx;
	libusb_hotplug_callback_handle handle;
	bool registered;
	char root[256];
	usb_match_t match;
	bool match_any;
	usb_event_fn on_event;
	void *userdata;
	event_queue_t events;
	pthread_t thread;
	bool thread_started;
	int quit; /* read by libusb_handle_events_timeout_completed */
	usb_presence_t present;  /* event thread only */
};

static void monitor_post(usb_monitor_t *mon, usb_event_kind_t kind, const usb_device_info_t *d)
{
	usb_event_t ev = { .kind = kind, .device = *d };
	int r = event_queue_post(&mon->events, &ev);
	if (r < 0)
		log_error(r, "usb: a hotplug event for %s was lost: %s", d->sysname, strerror(-r));
}

/* Runs on the event thread, inside libusb_handle_events. */
static int hotplug_cb(libusb_context *ctx, libusb_device *dev, libusb_hotplug_event event, void *userdata)
{
	usb_monitor_t *mon = userdata;
	usb_device_info_t d;
	info_from_libusb(dev, &d);
	if (event == LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED) {
		fill_from_sysfs(mon->root, &d);
		if (!libusb_is_hub(dev) && usb_presence_arrived(&mon->present, mon->match_any ? NULL : &mon->match, &d) > 0)
			monitor_post(mon, USB_EVENT_ARRIVED, &d);
	} else if (usb_presence_left(&mon->present, d.sysname, &d))
		monitor_post(mon, USB_EVENT_LEFT, &d);
	return 0;
}

static void *monitor_thread(void *arg)
{
	usb_monitor_t *mon = arg;
	while (!__atomic_load_n(&mon->quit, __ATOMIC_ACQUIRE)) {
		struct timeval tv = { 1, 0 };
		libusb_handle_events_timeout_completed(mon->ctx, &tv, &mon->quit);
	}
	return NULL;
}

void usb_monitor_close(usb_monitor_t *mon)
{
	if (!mon)
		return;
	if (mon->thread_started) {
		__atomic_store_n(&mon->quit, 1, __ATOMIC_RELEASE);
		libusb_interrupt_event_handler(mon->ctx);
		pthread_join(mon->thread, NULL);
	}
	if (mon->registered)
		libusb_hotplug_deregister_callback(mon->ctx, mon->handle);
	if (mon->ctx)
		libusb_exit(mon->ctx);
	event_queue_done(&mon->events);
	usb_presence_done(&mon->present);
	free(mon);
}

static void usb_monitor_closep(usb_monitor_t **mon)
{
	usb_monitor_close(*mon);
}

int usb_monitor_open(const char *sysfs_root, const usb_match_t *match, usb_event_fn on_event, void *userdata,
		     usb_monitor_t **ret)
{
	usb_monitor_t *mon = calloc(1, sizeof *mon);
	if (!mon)
		return -ENOMEM;
	_cleanup_(usb_monitor_closep) usb_monitor_t *owned = mon;
	int r = event_queue_init(&mon->events, sizeof(usb_event_t));
	if (r < 0)
		return r;
	snprintf(mon->root, sizeof mon->root, "%s", root_or_default(sysfs_root));
	mon->match_any = !match;
	if (match)
		mon->match = *match;
	mon->on_event = on_event;
	mon->userdata = userdata;

	r = libusb_init(&mon->ctx);
	if (r < 0) {
		mon->ctx = NULL;
		log_debug("usb: libusb cannot start (%s): no USB, no hotplug", libusb_strerror(r));
		return -ENODEV;
	}
	if (!libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG))
		return -EOPNOTSUPP;
	r = libusb_hotplug_register_callback(mon->ctx,
		LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED | LIBUSB_HOTPLUG_EVENT_DEVICE_LEFT, LIBUSB_HOTPLUG_ENUMERATE,
		match ? match->vid : LIBUSB_HOTPLUG_MATCH_ANY, match ? match->pid : LIBUSB_HOTPLUG_MATCH_ANY,
		LIBUSB_HOTPLUG_MATCH_ANY, hotplug_cb, mon, &mon->handle);
	if (r < 0)
		return log_error(-EIO, "usb: cannot register for hotplug events: %s", libusb_strerror(r));
	mon->registered = true;
	r = pthread_create(&mon->thread, NULL, monitor_thread, mon);
	if (r)
		return -r;
	mon->thread_started = true;
	*ret = TAKE_PTR(owned);
	return 0;
}

int usb_monitor_fd(const usb_monitor_t *mon)
{
	return mon->events.efd;
}

int usb_monitor_dispatch(usb_monitor_t *mon)
{
	_cleanup_free_ usb_event_t *events = NULL;
	int n = event_queue_take(&mon->events, (void **)&events);
	for (int i = 0; i < n; i++)
		mon->on_event(mon->userdata, &events[i]);
	return n;
}
