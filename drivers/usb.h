/*
 * usb.h — finding the mill's controller (or the VFD's RS-485 adapter) on
 * USB, so a configuration can say `usb:1a86:7523` instead of a tty name
 * that changes with plugging order, and noticing when it is unplugged and
 * plugged back.
 *
 * libusb-1.0 enumerates the devices and delivers hotplug events; sysfs
 * supplies what libusb cannot give without opening the device (serial
 * number, product string) and the one thing libusb does not know at all:
 * which tty the kernel made for it. A device at bus 1, ports 1.4 is the
 * sysfs directory bus/usb/devices/1-1.4; its interfaces are 1-1.4:1.0, ...;
 * a usb-serial driver (ftdi_sio, ch341, cp210x) puts ttyUSB<n> inside the
 * interface directory, cdc_acm puts tty/ttyACM<n>. The sysfs root is a
 * parameter (NULL means "/sys") so all of this runs on a fake tree in tests.
 *
 * A machine without USB (no /dev/bus/usb, libusb_init failing) has no
 * devices: the list is empty, not an error.
 */
#ifndef PITMILL_DRIVERS_USB_H
#define PITMILL_DRIVERS_USB_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef struct usb_match {
	uint16_t vid, pid;
	char serial[128];     /* "" matches any serial */
} usb_match_t;

/* Parses "VID:PID" or "VID:PID:SERIAL" (VID and PID four hex digits at
 * most). On error -EINVAL with a message saying what was wrong. */
int usb_match_parse(const char *text, usb_match_t *m, char *err, size_t errsz);

typedef struct usb_device_info {
	char sysname[32];     /* "1-1.4": the sysfs name, bus-port.port... */
	uint16_t vid, pid;
	unsigned bus, address;
	char serial[128], manufacturer[128], product[128];
	char tty[64];         /* "/dev/ttyUSB0", or "" when it has none */
} usb_device_info_t;

bool usb_match_device(const usb_match_t *m, const usb_device_info_t *d);

/* Lists the USB devices (hubs left out) through libusb, with strings and
 * tty from sysfs. `match` may be NULL. *ret is malloc'd (NULL when none). */
int usb_list(const char *sysfs_root, const usb_match_t *match, usb_device_info_t **ret, size_t *n);
/* The same list read from sysfs alone (a fake tree, or a container where
 * libusb cannot start). */
int usb_list_sysfs(const char *sysfs_root, const usb_match_t *match, usb_device_info_t **ret, size_t *n);
/* The tty of the device `sysname`: -ENOENT when it has none. */
int usb_tty_of(const char *sysfs_root, const char *sysname, char *tty, size_t ttysz);
/* The tty of the one device that matches: -ENOENT when none does,
 * -ENOTUNIQ when several do (add a serial), with the reason in err.
 * `from_sysfs` lists with usb_list_sysfs instead of libusb. */
int usb_find_tty(const char *sysfs_root, bool from_sysfs, const usb_match_t *m, char *tty, size_t ttysz,
		 char *err, size_t errsz);

/* Hotplug: a libusb event thread watches for matching devices and hands
 * ARRIVED / LEFT events to the caller's loop through an eventfd, like
 * drivers/spindle.h. Devices present when the monitor opens arrive first.
 * A LEFT event carries what was known when the device arrived. */
typedef enum usb_event_kind {
	USB_EVENT_ARRIVED,
	USB_EVENT_LEFT,
} usb_event_kind_t;

typedef struct usb_event {
	usb_event_kind_t kind;
	usb_device_info_t device;
} usb_event_t;

typedef void (*usb_event_fn)(void *userdata, const usb_event_t *ev);

/* The matching devices the monitor has seen arrive: a departing device's
 * serial and tty are gone from sysfs with it, so LEFT reports what it
 * arrived with. Kept apart from libusb so it is tested without devices. */
typedef struct usb_presence {
	usb_device_info_t *v;
	size_t n, cap;
} usb_presence_t;

/* 1 when `d` matches (m NULL: any) and was not yet present — report
 * ARRIVED; 0 when it is to be ignored; -ENOMEM. */
int usb_presence_arrived(usb_presence_t *p, const usb_match_t *m, const usb_device_info_t *d);
/* true when the device at `sysname` was present — report LEFT with *ret. */
bool usb_presence_left(usb_presence_t *p, const char *sysname, usb_device_info_t *ret);
void usb_presence_done(usb_presence_t *p);
typedef struct usb_monitor usb_monitor_t;

/* -ENODEV when the machine has no USB, -EOPNOTSUPP when libusb has no
 * hotplug support here: the caller then goes on without hotplug. */
int usb_monitor_open(const char *sysfs_root, const usb_match_t *match, usb_event_fn on_event, void *userdata,
		     usb_monitor_t **ret);
void usb_monitor_close(usb_monitor_t *mon);
int usb_monitor_fd(const usb_monitor_t *mon);
/* Delivers pending events; returns how many. */
int usb_monitor_dispatch(usb_monitor_t *mon);

#endif
