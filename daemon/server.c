/*
 * server.c — see server.h.
 */
#include "daemon/server.h"
#include "daemon/commands.h"
#include "daemon/commands_machine.h"
#include "common/log.h"
#include "common/macro.h"

#include <acl/libacl.h>
#include <ctype.h>
#include <fcntl.h>
#include <grp.h>
#include <stdarg.h>
#include <sys/acl.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>

typedef size_t (*describe_path_fn)(const char *rest, const char *path, char *out, size_t outsz);

/* A path of the daemon's as it reads inside a JSON string, and what a
 * client reads instead. */
typedef struct server_path {
	char *text;
	describe_path_fn describe;
} server_path_t;

struct server {
	daemon_t *daemon;
	int listen_fd;
	bool owns_path;             /* we created the socket file (not systemd) */
	sd_event_source *listen_source;
	sd_event_source *reaper;    /* frees dropped clients outside any callback that holds them */
	client_t *clients;
	size_t n_clients;
	unsigned next_serial;
	log_ratelimit_t refusals;   /* client_log_refusal's */
	server_path_t paths[2];     /* the spool and the config file, as no reply may name them */
};

/* Requests one client may have answered in one turn of the loop; the rest
 * of what it sent waits for its next turn, after every other ready source
 * has had one. */
#define CLIENT_LINES_PER_TURN 16
/* Unsent output past which a client's requests wait until it reads: half of
 * max_output, at most 256 KiB. One reply may still go over it, events to a
 * watcher may too, and only max_output drops a client. */
#define CLIENT_OUTPUT_HIGH_WATER (256u * 1024)

static void client_free(client_t *c)
{
	server_t *s = c->server;
	for (client_t **p = &s->clients; *p; p = &(*p)->next)
		if (*p == c) {
			*p = c->next;
			break;
		}
	s->n_clients--;
	commands_machine_client_gone(s->daemon, c);
	sd_event_source_disable_unref(c->io);
	sd_event_source_disable_unref(c->backlog_source);
	close(c->fd);
	frame_reader_free(&c->in);
	frame_writer_free(&c->out);
	free(c->groups);
	free(c);
}

/* Backpressure: a client that does not read its replies is not read from. */
static bool client_output_full(const client_t *c)
{
	return c->out.len >= MIN(c->out.max_buffer / 2, (size_t)CLIENT_OUTPUT_HIGH_WATER);
}

/* Its next request waits: its output is full, or a reply still waits for
 * the disk (replies go in request order). */
static bool client_must_wait(const client_t *c)
{
	return client_output_full(c) || c->replies_awaiting_disk > 0;
}

static void client_update_events(client_t *c)
{
	bool take_input = !c->closing && !c->dead && !client_must_wait(c);
	uint32_t ev = take_input ? EPOLLIN : 0;
	if (frame_pending(&c->out))
		ev |= EPOLLOUT;
	sd_event_source_set_io_events(c->io, ev);
	/* Lines already read wait for no socket event: a turn of their own
	 * serves them. */
	sd_event_source_set_enabled(c->backlog_source, take_input && c->backlog ? SD_EVENT_ONESHOT : SD_EVENT_OFF);
}

/* Writes what the socket takes; closes a client that is done or broken. */
static int client_flush(client_t *c)
{
	int r = frame_flush(&c->out, c->fd);
	if (r < 0 || (r == 0 && c->closing)) {
		if (r < 0 && r != -EPIPE && r != -ECONNRESET)
			log_debug("client %u: write failed: %s", c->serial, strerror(-r));
		client_free(c);
		return -1;
	}
	if (r == 0)
		frame_writer_release(&c->out);
	client_update_events(c);
	return 0;
}

/* Marks a client for freeing by the reaper; it gets nothing more. */
static void client_kill(client_t *c)
{
	c->dead = true;
	shutdown(c->fd, SHUT_RDWR);
	sd_event_source_set_enabled(c->io, SD_EVENT_OFF);
	sd_event_source_set_enabled(c->server->reaper, SD_EVENT_ONESHOT);
}

static int on_reap(sd_event_source *s, void *userdata)
{
	server_t *srv = userdata;
	for (client_t *c = srv->clients, *next; c; c = next) {
		next = c->next;
		if (c->dead)
			client_free(c);
	}
	return 0;
}

static bool path_char(char ch)
{
	return isalnum((unsigned char)ch) || strchr("._-/", ch);
}

/* What a client reads instead of a path under the spool: a path names the
 * daemon's machine, not anything a client can use, and says more about the
 * server than it needs to. The planner child's messages name the image it
 * read ("…/spool/jobs/7/image"); any other spool path reads as the job's
 * file or directory, or "the spool". */
static size_t describe_spool_path(const char *rest, const char *path, char *out, size_t outsz)
{
	unsigned job;
	int n = 0;
	if (sscanf(rest, "/jobs/%u%n", &job, &n) == 1 && n > 6) {
		const char *name = rest + n;
		size_t name_len = 0;
		if (*name == '/')
			while (path_char(name[1 + name_len]) && name[1 + name_len] != '/')
				name_len++;
		size_t used = name_len ? 1 + name_len : 0;
		if (name_len == strlen("image") && !strncmp(name + 1, "image", name_len))
			snprintf(out, outsz, "the submitted image");
		else if (name_len)
			snprintf(out, outsz, "%.*s of job %u", (int)name_len, name + 1, job);
		else
			snprintf(out, outsz, "job %u's directory", job);
		return (size_t)n + used;
	}
	size_t len = 0;
	while (path_char(rest[len]))
		len++;
	snprintf(out, outsz, "the spool");
	return len;
}

/* The config file by its name alone: a person on the daemon's machine
 * knows where that is ("set [machine] driver in pitmill.conf"). */
static size_t describe_config_path(const char *rest, const char *path, char *out, size_t outsz)
{
	const char *slash = strrchr(path, '/');
	snprintf(out, outsz, "%s", slash ? slash + 1 : path);
	return 0;
}

/* The line with every occurrence of one path replaced (stolen; a new line,
 * or the same one when it names none; NULL when out of memory). */
static char *without_path(const server_path_t *path, char *line)
{
	if (!line || !path->text || !strstr(line, path->text))
		return line;
	size_t plen = strlen(path->text);
	_cleanup_free_ char *in = line;
	char *out = NULL;
	size_t out_len = 0;
	FILE *f = open_memstream(&out, &out_len);
	if (!f)
		return NULL;
	for (const char *p = in, *hit; *p; p = hit) {
		hit = strstr(p, path->text);
		if (!hit) {
			fputs(p, f);
			break;
		}
		fwrite(p, 1, (size_t)(hit - p), f);
		char what[128];
		hit += plen;
		hit += path->describe(hit, path->text, what, sizeof what);
		fputs(what, f);
	}
	if (fclose(f) != 0) {
		free(out);
		return NULL;
	}
	return out;
}

void client_send(client_t *c, char *line)
{
	for (size_t i = 0; i < ARRAY_SIZE(c->server->paths); i++)
		line = without_path(&c->server->paths[i], line);
	if (c->dead) {
		free(line);
		return;
	}
	if (!line) {
		log_error(-ENOMEM, "client %u: out of memory encoding a message", c->serial);
		return;
	}
	int r = frame_queue(&c->out, line, strlen(line));
	free(line);
	if (r == -ENOBUFS) {
		/* The client does not read: dropping it is the only way to keep
		 * its backlog from growing without bound. */
		log_warning(0, "client %u (uid %u): dropped, %zu bytes of output unread (max_output)", c->serial,
			    (unsigned)c->uid, c->out.len);
		client_kill(c);
		return;
	}
	if (r < 0)
		log_error(r, "client %u: cannot queue output: %s", c->serial, strerror(-r));
	/* Flushing later (on EPOLLOUT) keeps the caller's client pointer valid. */
	client_update_events(c);
}

void client_reply(client_t *c, const json_t *id, json_t *fields)
{
	client_send(c, proto_encode_reply(id, fields));
}

typedef struct reply_awaiting_disk {
	server_t *server;
	unsigned serial;  /* the client, if it is still there when the disk is done */
	char *line;
} reply_awaiting_disk_t;

static client_t *server_find_client(server_t *s, unsigned serial)
{
	for (client_t *c = s->clients; c; c = c->next)
		if (c->serial == serial && !c->dead)
			return c;
	return NULL;
}

static void on_reply_durable(void *userdata, int result)
{
	reply_awaiting_disk_t *p = userdata;
	client_t *c = server_find_client(p->server, p->serial);
	/* A failed write was logged as it failed; the change holds in memory
	 * and the client is told it happened, as it did. */
	if (c) {
		c->replies_awaiting_disk--;
		client_send(c, TAKE_PTR(p->line));
	}
	free(p->line);
	free(p);
}

void client_reply_durable(client_t *c, const json_t *id, json_t *fields)
{
	durable_t *w = c->server->daemon->durable;
	if (!w || !durable_pending(w)) {
		client_reply(c, id, fields);
		return;
	}
	reply_awaiting_disk_t *p = calloc(1, sizeof *p);
	char *line = proto_encode_reply(id, fields);
	if (!p || !line || durable_barrier(w, on_reply_durable, p) < 0) {
		free(p);
		client_send(c, line); /* out of memory: better told now than never */
		return;
	}
	*p = (reply_awaiting_disk_t){ .server = c->server, .serial = c->serial, .line = line };
	c->replies_awaiting_disk++;
	client_update_events(c);
}

void client_error(client_t *c, const json_t *id, const char *code, const char *fmt, ...)
{
	char msg[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	client_send(c, proto_encode_error(id, code, msg));
}

void client_log_refusal(client_t *c, enum log_level level, const char *fmt, ...)
{
	char msg[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	log_ratelimited(&c->server->refusals, level, "client %u (uid %u): %s", c->serial, (unsigned)c->uid, msg);
}

void server_broadcast(server_t *s, const char *line)
{
	for (client_t *c = s->clients, *next; c; c = next) {
		next = c->next;
		if (c->watching && !c->closing && !c->dead)
			client_send(c, strdup(line));
	}
}

int client_take_fd(client_t *c)
{
	return frame_take_fd(&c->in);
}

size_t client_line_fds(const client_t *c)
{
	return frame_line_fds(&c->in);
}

static bool in_group(const client_t *c, gid_t gid)
{
	if (c->gid == gid)
		return true;
	for (size_t i = 0; i < c->n_groups; i++)
		if (c->groups[i] == gid)
			return true;
	return false;
}

bool client_may_operate(const client_t *c, const daemon_config_t *cfg)
{
	return c->uid == 0 || c->uid == geteuid() || (cfg->has_operator_gid && in_group(c, cfg->operator_gid));
}

bool client_may_submit(const client_t *c, const daemon_config_t *cfg)
{
	return client_may_operate(c, cfg) || (cfg->has_submit_gid && in_group(c, cfg->submit_gid));
}

static void client_handle_line(client_t *c, const char *line, size_t len)
{
	daemon_t *d = c->server->daemon;
	proto_request_t req;
	const char *code;
	char err[512];
	int r = proto_decode_request(line, len, d->cfg.max_line, &req, &code, err, sizeof err);
	if (r < 0) {
		client_log_refusal(c, LOG_LEVEL_INFO, "rejected request: %s", err);
		client_send(c, proto_encode_error(req.id, code, err));
		if (r == -EMSGSIZE)
			c->closing = true;
	} else {
		commands_dispatch(d, c, &req);
	}
	proto_request_done(&req);
}

/* Why the line loop stopped: the reader's verdict once no line is left. */
static void client_check_input(client_t *c, int r)
{
	if (r == -EMSGSIZE) {
		client_log_refusal(c, LOG_LEVEL_INFO, "request line over the limit, closing");
		client_error(c, NULL, PROTO_E_TOO_LONG,
			     "a request line may be at most %llu bytes (%llu with image_base64); closing",
			     (unsigned long long)c->server->daemon->cfg.max_line,
			     (unsigned long long)c->server->daemon->cfg.max_inline_line);
		c->closing = true;
	} else if (c->in.fd_overflow) {
		client_error(c, NULL, PROTO_E_BAD_REQUEST,
			     "too many file descriptors passed (at most %d pending); closing", FRAME_MAX_FDS);
		c->closing = true;
	}
}

/* One turn: the lines already read, then more from the socket, until the
 * turn's budget is spent, the client's unsent output is full, or the socket
 * has nothing more. Lines left over set `backlog` for a later turn. */
static void client_serve(client_t *c)
{
	unsigned budget = CLIENT_LINES_PER_TURN;
	c->backlog = false;
	while (!c->closing && !c->dead) {
		char *line;
		size_t len;
		int r = 0;
		while (!(c->backlog = budget == 0 || client_must_wait(c)) &&
		       (r = frame_next_line(&c->in, &line, &len)) == 1) {
			budget--;
			if (len > 0)
				client_handle_line(c, line, len);
			frame_drop_line_fds(&c->in);
			if (c->closing || c->dead)
				return;
		}
		if (c->backlog)
			return;
		client_check_input(c, r);
		if (c->closing)
			return;
		r = frame_read(&c->in, c->fd);
		if (r == -EAGAIN)
			break;
		if (r <= 0) {
			if (r < 0 && r != -ECONNRESET)
				log_debug("client %u: read failed: %s", c->serial, strerror(-r));
			/* End of stream: answer nothing more, but let queued output go. */
			c->closing = true;
		}
	}
	frame_reader_release(&c->in);
}

static int on_client(sd_event_source *s, int fd, uint32_t revents, void *userdata)
{
	client_t *c = userdata;
	if (c->dead)
		return 0;
	if ((revents & (EPOLLIN | EPOLLHUP | EPOLLERR)) && !c->closing && !client_must_wait(c))
		client_serve(c);
	client_flush(c);
	return 0;
}

static int on_client_backlog(sd_event_source *s, void *userdata)
{
	client_t *c = userdata;
	if (c->dead)
		return 0;
	client_serve(c);
	client_flush(c);
	return 0;
}

static void read_credentials(client_t *c)
{
	struct ucred cred;
	socklen_t len = sizeof cred;
	if (getsockopt(c->fd, SOL_SOCKET, SO_PEERCRED, &cred, &len) == 0) {
		c->uid = cred.uid;
		c->gid = cred.gid;
		c->pid = cred.pid;
	} else {
		c->uid = (uid_t)-1;
		c->gid = (gid_t)-1;
	}
	/* SO_PEERGROUPS reports the supplementary groups the peer had when it
	 * connected; ERANGE tells how much room they need. */
	len = 0;
	if (getsockopt(c->fd, SOL_SOCKET, SO_PEERGROUPS, NULL, &len) < 0 && errno == ERANGE && len > 0) {
		c->groups = malloc(len);
		if (c->groups && getsockopt(c->fd, SOL_SOCKET, SO_PEERGROUPS, c->groups, &len) == 0)
			c->n_groups = len / sizeof(gid_t);
	}
}

json_t *client_hello_fields(client_t *c)
{
	const daemon_config_t *cfg = &c->server->daemon->cfg;
	json_t *roles = json_array();
	if (client_may_submit(c, cfg))
		json_array_append_new(roles, json_string("submit"));
	if (client_may_operate(c, cfg))
		json_array_append_new(roles, json_string("operate"));
	return json_pack("{s:[i,i],s:s,s:I,s:I,s:I,s:o}", "version", PROTOCOL_VERSION_MAJOR, PROTOCOL_VERSION_MINOR,
			 "server", "pitmilld", "max_line", (json_int_t)cfg->max_line, "max_inline_line",
			 (json_int_t)cfg->max_inline_line, "uid", (json_int_t)c->uid, "roles", roles);
}

static void send_hello(client_t *c)
{
	client_send(c, proto_encode_hello(client_hello_fields(c)));
}

static int on_listen(sd_event_source *src, int fd, uint32_t revents, void *userdata)
{
	server_t *s = userdata;
	daemon_t *d = s->daemon;
	for (;;) {
		int cfd = accept4(fd, NULL, NULL, SOCK_NONBLOCK | SOCK_CLOEXEC);
		if (cfd < 0) {
			if (errno != EAGAIN && errno != EINTR && errno != ECONNABORTED)
				log_warning(negative_errno(), "accept failed: %m");
			return 0;
		}
		client_t *c = calloc(1, sizeof *c);
		if (!c) {
			close(cfd);
			return 0;
		}
		c->server = s;
		c->fd = cfd;
		c->serial = ++s->next_serial;
		frame_reader_init(&c->in, d->cfg.max_line, d->cfg.max_inline_line);
		frame_writer_init(&c->out, d->cfg.max_output);
		read_credentials(c);
		c->next = s->clients;
		s->clients = c;
		s->n_clients++;
		if (sd_event_add_io(d->event, &c->io, cfd, EPOLLIN, on_client, c) < 0 ||
		    sd_event_add_defer(d->event, &c->backlog_source, on_client_backlog, c) < 0 ||
		    sd_event_source_set_enabled(c->backlog_source, SD_EVENT_OFF) < 0) {
			client_free(c);
			continue;
		}
		/* The hello first, even to a client refused: it says who answers
		 * and which protocol, so the refusal that follows reads right. */
		send_hello(c);
		if (s->n_clients > d->cfg.max_clients) {
			client_log_refusal(c, LOG_LEVEL_WARNING, "refused, %u clients connected (max_clients)",
					   d->cfg.max_clients);
			client_error(c, NULL, PROTO_E_BUSY, "pitmilld already serves %u clients (max_clients); try again later",
				     d->cfg.max_clients);
			c->closing = true;
			client_update_events(c);
			continue;
		}
		log_debug("client %u: connected, uid %u pid %d", c->serial, (unsigned)c->uid, (int)c->pid);
	}
}

static void acl_freep(acl_t *acl) { if (*acl) acl_free(*acl); }

/* A socket file has one group, the submit group; connecting needs write
 * permission on it. Operators reach it through a POSIX ACL entry for the
 * operator group, so an operator need not be in both groups. The ACL is
 * built from the file's mode each time (idempotent across restarts under
 * socket activation, where the file outlives the daemon) and its mask
 * recalculated so the entry takes effect. */
static int grant_operators(const char *path, gid_t operator_gid)
{
	struct stat st;
	if (stat(path, &st) < 0)
		return negative_errno();
	_cleanup_(acl_freep) acl_t acl = acl_from_mode(st.st_mode);
	acl_entry_t entry;
	acl_permset_t perms;
	if (!acl || acl_create_entry(&acl, &entry) < 0 || acl_set_tag_type(entry, ACL_GROUP) < 0 ||
	    acl_set_qualifier(entry, &operator_gid) < 0 || acl_get_permset(entry, &perms) < 0 ||
	    acl_clear_perms(perms) < 0 || acl_add_perm(perms, ACL_READ | ACL_WRITE) < 0 || acl_calc_mask(&acl) < 0 ||
	    acl_set_file(path, ACL_TYPE_ACCESS, acl) < 0)
		return negative_errno();
	return 0;
}

static void open_to_operators(const daemon_config_t *cfg, const char *path)
{
	if (!cfg->has_operator_gid || (cfg->has_submit_gid && cfg->operator_gid == cfg->submit_gid))
		return;
	int r = grant_operators(path, cfg->operator_gid);
	if (r < 0)
		log_warning(r, "cannot give group %s access to %s (%s): its members can connect only if they are in "
			       "the submit group %s too",
			    cfg->operator_group, path, strerror(-r), cfg->has_submit_gid ? cfg->submit_group : "(none)");
}

/* The path of a socket systemd passed, for its ACL; empty if it has none. */
static void listener_path(int fd, char *path, size_t size)
{
	struct sockaddr_un sa = { 0 };
	socklen_t len = sizeof sa;
	path[0] = 0;
	if (getsockname(fd, (struct sockaddr *)&sa, &len) == 0 && sa.sun_family == AF_UNIX && sa.sun_path[0])
		snprintf(path, size, "%.*s", (int)sizeof sa.sun_path, sa.sun_path);
}

/* A socket file is stale when connecting to it is refused; another daemon's
 * live socket (one with its own spool) is never taken over. */
static bool someone_listens(const struct sockaddr_un *sa)
{
	_cleanup_close_ int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
	return fd >= 0 && (connect(fd, (const struct sockaddr *)sa, sizeof *sa) == 0 || errno == EAGAIN);
}

/* A socket systemd passed, or one we create. Creating one replaces only a
 * stale socket file, never any other kind of file. */
static int open_listener(server_t *s, daemon_t *d)
{
	const daemon_config_t *cfg = &d->cfg;
	if (d->listen.socket >= 0) {
		s->listen_fd = TAKE_FD(d->listen.socket);
		/* systemd passes it blocking unless the unit says NonBlocking=yes,
		 * and on_listen accepts until EAGAIN: a blocking socket would
		 * stall the whole loop in accept() after the first client. */
		int flags = fcntl(s->listen_fd, F_GETFL);
		if (flags < 0 || fcntl(s->listen_fd, F_SETFL, flags | O_NONBLOCK) < 0)
			return log_error(negative_errno(), "cannot make the socket systemd passed non-blocking: %m");
		char path[sizeof ((struct sockaddr_un *)0)->sun_path + 1];
		listener_path(s->listen_fd, path, sizeof path);
		if (path[0])
			open_to_operators(cfg, path);
		log_info("listening on the socket systemd passed");
		return 0;
	}
	struct sockaddr_un sa = { .sun_family = AF_UNIX };
	if (strlen(cfg->socket_path) >= sizeof sa.sun_path)
		return log_error(-ENAMETOOLONG, "[daemon] socket = \"%s\" is longer than %zu bytes", cfg->socket_path,
				 sizeof sa.sun_path - 1);
	strcpy(sa.sun_path, cfg->socket_path);
	struct stat st;
	if (lstat(cfg->socket_path, &st) == 0) {
		if (!S_ISSOCK(st.st_mode))
			return log_error(-EEXIST, "%s exists and is not a socket; refusing to replace it", cfg->socket_path);
		if (someone_listens(&sa))
			return log_error(-EADDRINUSE, "another process is listening on %s; stop it, or give this pitmilld "
					 "its own [daemon] socket", cfg->socket_path);
		unlink(cfg->socket_path);
	}
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
	if (fd < 0)
		return log_error(negative_errno(), "socket: %m");
	/* Bind with a restrictive umask, then open to the group: no moment
	 * exists where the socket is reachable by everyone. */
	mode_t old = umask(0177);
	int r = bind(fd, (struct sockaddr *)&sa, sizeof sa);
	umask(old);
	if (r < 0) {
		r = negative_errno();
		close(fd);
		return log_error(r, "cannot bind %s: %s", cfg->socket_path, strerror(-r));
	}
	if (cfg->has_submit_gid && chown(cfg->socket_path, (uid_t)-1, cfg->submit_gid) < 0)
		log_warning(negative_errno(), "cannot give %s to group %s: %m", cfg->socket_path, cfg->submit_group);
	if (chmod(cfg->socket_path, 0660) < 0)
		log_warning(negative_errno(), "cannot chmod %s: %m", cfg->socket_path);
	open_to_operators(cfg, cfg->socket_path);
	if (listen(fd, SOMAXCONN) < 0) {
		r = negative_errno();
		close(fd);
		return log_error(r, "listen: %m");
	}
	s->listen_fd = fd;
	s->owns_path = true;
	log_info("listening on %s", cfg->socket_path);
	return 0;
}

/* A path as jansson writes it inside a string, to find it in encoded lines. */
static void learn_path(server_path_t *p, const char *path, describe_path_fn describe)
{
	free(p->text);
	p->text = NULL;
	p->describe = describe;
	json_t *str = path ? json_string(path) : NULL;
	char *text = str ? json_dumps(str, JSON_ENCODE_ANY) : NULL;
	json_decref(str);
	if (text && strlen(text) > 2) {
		text[strlen(text) - 1] = 0;
		p->text = strdup(text + 1);
	}
	free(text);
}

static void server_learn_paths(server_t *s)
{
	learn_path(&s->paths[0], s->daemon->cfg.spool_dir, describe_spool_path);
	learn_path(&s->paths[1], s->daemon->config_path, describe_config_path);
}

int server_new(daemon_t *d, server_t **ret)
{
	server_t *s = calloc(1, sizeof *s);
	if (!s)
		return -ENOMEM;
	s->daemon = d;
	s->listen_fd = -1;
	server_learn_paths(s);
	int r = open_listener(s, d);
	if (r >= 0)
		r = sd_event_add_io(d->event, &s->listen_source, s->listen_fd, EPOLLIN, on_listen, s);
	if (r >= 0)
		r = sd_event_add_defer(d->event, &s->reaper, on_reap, s);
	if (r >= 0)
		r = sd_event_source_set_enabled(s->reaper, SD_EVENT_OFF);
	if (r < 0) {
		server_free(s);
		return r;
	}
	*ret = s;
	return 0;
}

void server_free(server_t *s)
{
	if (!s)
		return;
	while (s->clients) {
		client_t *c = s->clients;
		frame_flush(&c->out, c->fd);
		client_free(c);
	}
	sd_event_source_disable_unref(s->listen_source);
	sd_event_source_disable_unref(s->reaper);
	if (s->listen_fd >= 0)
		close(s->listen_fd);
	if (s->owns_path)
		unlink(s->daemon->cfg.socket_path);
	for (size_t i = 0; i < ARRAY_SIZE(s->paths); i++)
		free(s->paths[i].text);
	free(s);
}

void server_reconfigure(server_t *s)
{
	server_learn_paths(s);
	for (client_t *c = s->clients; c; c = c->next) {
		c->in.max_line = s->daemon->cfg.max_line;
		c->in.max_inline_line = MAX(s->daemon->cfg.max_line, s->daemon->cfg.max_inline_line);
		c->out.max_buffer = s->daemon->cfg.max_output;
	}
}

size_t server_count_clients(const server_t *s)
{
	return s->n_clients;
}
