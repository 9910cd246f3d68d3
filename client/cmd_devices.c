/*
 * cmd_devices.c — `pitmill devices`: the USB devices that could be the
 * mill's controller or the spindle's RS-485 adapter, with the tty each one
 * got, so a configuration can name `usb:VID:PID[:SERIAL]` rather than a
 * /dev/ttyUSB<n> that changes with plugging order.
 *
 *   pitmill devices [--json] [--match VID:PID[:SERIAL]] [--sysfs DIR]
 *
 * No device is not an error: a machine without USB prints that it found
 * none and exits 0. --sysfs reads a sysfs tree at DIR instead of asking
 * libusb (for containers without /dev/bus/usb, and for tests).
 */
#include "client/commands.h"
#include "common/macro.h"
#include "drivers/usb.h"

#include <getopt.h>
#include <jansson.h>
#include <stdio.h>
#include <string.h>

static const char devices_usage[] = "[--json] [--match VID:PID[:SERIAL]] [--sysfs DIR]";

static int print_json(const usb_device_info_t *devs, size_t n)
{
	json_t *list = json_array();
	for (size_t i = 0; i < n; i++) {
		const usb_device_info_t *d = &devs[i];
		char vid[8], pid[8];
		snprintf(vid, sizeof vid, "%04x", d->vid);
		snprintf(pid, sizeof pid, "%04x", d->pid);
		json_t *o = json_pack("{s:s, s:s, s:s, s:s, s:s, s:s, s:s, s:i, s:i}", "vid", vid, "pid", pid, "serial",
				      d->serial, "manufacturer", d->manufacturer, "product", d->product, "tty", d->tty,
				      "path", d->sysname, "bus", (int)d->bus, "address", (int)d->address);
		if (!o) {
			fprintf(stderr, "pitmill devices: cannot describe %s (%04x:%04x) in JSON\n", d->sysname, d->vid, d->pid);
			json_decref(list);
			return EXIT_FAILED;
		}
		json_array_append_new(list, o);
	}
	char *text = json_dumps(list, JSON_INDENT(2));
	json_decref(list);
	if (!text)
		return EXIT_FAILED;
	puts(text);
	free(text);
	return EXIT_OK;
}

static void print_table(const usb_device_info_t *devs, size_t n)
{
	printf("%-9s  %-20s  %-32s  %-14s  %s\n", "VID:PID", "SERIAL", "PRODUCT", "TTY", "PATH");
	for (size_t i = 0; i < n; i++) {
		const usb_device_info_t *d = &devs[i];
		char product[160];
		snprintf(product, sizeof product, "%s%s%s", d->manufacturer, d->manufacturer[0] && d->product[0] ? " " : "",
			 d->product);
		printf("%04x:%04x  %-20s  %-32s  %-14s  %s\n", d->vid, d->pid, d->serial[0] ? d->serial : "-",
		       product[0] ? product : "-", d->tty[0] ? d->tty : "-", d->sysname);
	}
}

int cmd_devices(int argc, char **argv)
{
	static const struct option options[] = {
		{ "json", no_argument, NULL, 'j' },
		{ "match", required_argument, NULL, 'm' },
		{ "sysfs", required_argument, NULL, 's' },
		{ "help", no_argument, NULL, 'h' },
		{ 0 },
	};
	bool json = false;
	const char *sysfs = NULL;
	usb_match_t match;
	const usb_match_t *filter = NULL;
	char err[256];

	for (int c; (c = getopt_long(argc, argv, "h", options, NULL)) != -1;) {
		switch (c) {
		case 'j':
			json = true;
			break;
		case 'm':
			if (usb_match_parse(optarg, &match, err, sizeof err) < 0) {
				fprintf(stderr, "pitmill devices: --match %s\n", err);
				return EXIT_USAGE;
			}
			filter = &match;
			break;
		case 's':
			sysfs = optarg;
			break;
		case 'h':
			printf("usage: pitmill devices %s\n"
			       "  --json          print the list as JSON\n"
			       "  --match ID      only devices with this VID:PID (and serial)\n"
			       "  --sysfs DIR     read the devices from a sysfs tree at DIR instead of libusb\n",
			       devices_usage);
			return EXIT_OK;
		default:
			fprintf(stderr, "usage: pitmill devices %s\n", devices_usage);
			return EXIT_USAGE;
		}
	}
	if (optind < argc) {
		fprintf(stderr, "pitmill devices: unexpected argument '%s'\nusage: pitmill devices %s\n", argv[optind],
			devices_usage);
		return EXIT_USAGE;
	}

	_cleanup_free_ usb_device_info_t *devs = NULL;
	size_t n = 0;
	int r = sysfs ? usb_list_sysfs(sysfs, filter, &devs, &n) : usb_list(NULL, filter, &devs, &n);
	if (r < 0) {
		fprintf(stderr, "pitmill devices: cannot list USB devices: %s\n", strerror(-r));
		return EXIT_FAILED;
	}
	if (json)
		return print_json(devs, n);
	if (n == 0) {
		printf(filter ? "no USB device matches\n" : "no USB devices found\n");
		return EXIT_OK;
	}
	print_table(devs, n);
	return EXIT_OK;
}
