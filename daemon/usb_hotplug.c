/*
 * usb_hotplug.c — [machine] device = usb:VID:PID[:SERIAL]: the controller
 * found by its USB id.
 *
 * After a replug the kernel may give the controller another ttyUSB
 * number, so its tty is looked up again at every open (usb_resolve_device,
 * from session.c's open). A hotplug monitor (drivers/usb.h) reconnects the
 * moment it is plugged in again, instead of at the next reconnect tick;
 * without hotplug (no USB here, or libusb without it) the reconnect timer
 * alone finds it.
 */
#include "daemon/session_internal.h"
#include "common/log.h"

#include <string.h>

int usb_resolve_device(session_t *s)
{
	if (!s->via_usb)
		return 0;
	char err[256];
	int r = usb_find_tty(NULL, false, &s->usb, s->usb_tty, sizeof s->usb_tty, err, sizeof err);
	if (r < 0)
		return log_warning(r, "machine: %s ([machine] device = %s); retrying", err, s->cfg.device_buf);
	s->cfg.device = s->usb_tty;
	return 0;
}

static void on_usb_event(void *userdata, const usb_event_t *ev)
{
	session_t *s = userdata;
	const usb_device_info_t *d = &ev->device;
	log_info("machine: USB %04x:%04x %s (%s) %s", d->vid, d->pid, d->product, d->sysname,
		 ev->kind == USB_EVENT_ARRIVED ? "plugged in" : "unplugged");
	/* Only while waiting to retry (no port, or one that went away): a port
	 * still connecting is not opened twice, which would reset the board
	 * twice. */
	if (ev->kind == USB_EVENT_ARRIVED && s->enabled && !s->connected &&
	    (!s->mill || mill_status(s->mill)->state == MILL_OFFLINE)) {
		sd_event_source_set_time(s->reconnect, session_now(s));
		sd_event_source_set_enabled(s->reconnect, SD_EVENT_ONESHOT);
	}
}

static int on_usb_io(sd_event_source *src, int fd, uint32_t revents, void *userdata)
{
	session_t *s = userdata;
	usb_monitor_dispatch(s->usb_monitor);
	return 0;
}

void usb_hotplug_close(session_t *s)
{
	s->usb_io = sd_event_source_disable_unref(s->usb_io);
	if (s->usb_monitor)
		usb_monitor_close(s->usb_monitor);
	s->usb_monitor = NULL;
}

void usb_hotplug_open(session_t *s)
{
	if (!s->via_usb || !s->enabled)
		return;
	int r = usb_monitor_open(NULL, &s->usb, on_usb_event, s, &s->usb_monitor);
	if (r >= 0)
		r = sd_event_add_io(s->d->event, &s->usb_io, usb_monitor_fd(s->usb_monitor), EPOLLIN, on_usb_io, s);
	if (r < 0) {
		log_info("machine: no USB hotplug events (%s); the controller is looked for every %llu s", strerror(-r),
			 (unsigned long long)(SESSION_RECONNECT_USEC / 1000000));
		usb_hotplug_close(s);
	}
}
