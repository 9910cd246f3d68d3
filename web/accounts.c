/*
 * accounts.c — see accounts.h.
 */
#include "web/accounts.h"
#include "common/fileio.h"
#include "common/log.h"
#include "common/macro.h"

#include <crypt.h>
#include <string.h>
#include <sys/random.h>

static const char *const role_names[] = {
	[ROLE_NONE] = "none", [ROLE_VIEWER] = "viewer", [ROLE_SUBMIT] = "submit", [ROLE_OPERATOR] = "operator",
};

const char *web_role_name(enum web_role role)
{
	return (unsigned)role < ARRAY_SIZE(role_names) ? role_names[role] : "none";
}

int web_role_from_name(const char *name, enum web_role *ret)
{
	for (size_t i = ROLE_VIEWER; i < ARRAY_SIZE(role_names); i++)
		if (!strcmp(name, role_names[i])) {
			*ret = (enum web_role)i;
			return 0;
		}
	return -EINVAL;
}

static time_t mono_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec;
}

static int random_token(char out[SESSION_TOKEN_LEN + 1])
{
	unsigned char bytes[SESSION_TOKEN_LEN / 2];
	if (getrandom(bytes, sizeof bytes, 0) != (ssize_t)sizeof bytes)
		return -EIO;
	for (size_t i = 0; i < sizeof bytes; i++)
		sprintf(out + 2 * i, "%02x", bytes[i]);
	return 0;
}

bool token_equal(const char *a, const char *b)
{
	size_t la = strlen(a), lb = strlen(b);
	unsigned char diff = la != lb;
	for (size_t i = 0; i < la && i < lb; i++)
		diff |= (unsigned char)(a[i] ^ b[i]);
	return diff == 0;
}

/* One "NAME:ROLE:HASH" line into *u; the message says what is wrong. */
static int parse_user_line(char *line, web_user_t *u, char *err, size_t errsz)
{
	char *role = strchr(line, ':');
	char *hash = role ? strchr(role + 1, ':') : NULL;
	if (!hash) {
		snprintf(err, errsz, "expected NAME:ROLE:HASH");
		return -EINVAL;
	}
	*role++ = 0;
	*hash++ = 0;
	if (!*line || strlen(line) >= sizeof ((web_session_t *)0)->user || strpbrk(line, " \t")) {
		snprintf(err, errsz, "user name '%s' must be 1 to 63 characters without spaces", line);
		return -EINVAL;
	}
	if (web_role_from_name(role, &u->role) < 0) {
		snprintf(err, errsz, "role '%s' of %s is not viewer, submit or operator", role, line);
		return -EINVAL;
	}
	if (hash[0] != '$') {
		snprintf(err, errsz, "the hash of %s is not a crypt(3) hash (make one with pitmill-web --hash-password)", line);
		return -EINVAL;
	}
	u->name = strdup(line);
	u->hash = strdup(hash);
	return u->name && u->hash ? 0 : -ENOMEM;
}

int accounts_load(accounts_t *a, const char *path, enum web_role anonymous_role)
{
	*a = (accounts_t){ .anonymous_role = anonymous_role };
	pthread_mutex_init(&a->lock, NULL);
	if (!path)
		return 0;
	a->required = true;
	_cleanup_free_ char *text = NULL;
	size_t len;
	int r = read_file_full(path, 1 << 20, &text, &len);
	if (r < 0) {
		fprintf(stderr, "pitmill-web: cannot read the users file %s: %s\n", path, strerror(-r));
		return r;
	}
	unsigned lineno = 0;
	for (char *save = NULL, *line = strtok_r(text, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
		lineno++;
		char *hash_sign = strchr(line, '#');
		if (hash_sign && (hash_sign == line || hash_sign[-1] == ' ' || hash_sign[-1] == '\t'))
			*hash_sign = 0;
		line[strcspn(line, "\r")] = 0;
		while (*line == ' ' || *line == '\t')
			line++;
		for (size_t n = strlen(line); n && (line[n - 1] == ' ' || line[n - 1] == '\t'); n--)
			line[n - 1] = 0;
		if (!*line)
			continue;
		web_user_t *grown = realloc(a->users, (a->n_users + 1) * sizeof *grown);
		if (!grown)
			return -ENOMEM;
		a->users = grown;
		char err[256];
		web_user_t *u = &a->users[a->n_users];
		*u = (web_user_t){ 0 };
		r = parse_user_line(line, u, err, sizeof err);
		if (r < 0) {
			free(u->name);
			free(u->hash);
			fprintf(stderr, "pitmill-web: %s:%u: %s\n", path, lineno, err);
			return r;
		}
		a->n_users++;
	}
	if (a->n_users == 0) {
		fprintf(stderr, "pitmill-web: the users file %s has no accounts; add NAME:ROLE:HASH lines\n", path);
		return -EINVAL;
	}
	return 0;
}

void accounts_free(accounts_t *a)
{
	for (size_t i = 0; i < a->n_users; i++) {
		free(a->users[i].name);
		free(a->users[i].hash);
	}
	free(a->users);
	pthread_mutex_destroy(&a->lock);
}

static web_session_t *find_locked(accounts_t *a, const char *id)
{
	time_t now = mono_s();
	for (size_t i = 0; i < MAX_SESSIONS; i++) {
		web_session_t *s = &a->sessions[i];
		if (!s->id[0] || !token_equal(s->id, id))
			continue;
		if (now - s->last_used > SESSION_IDLE_S) {
			*s = (web_session_t){ 0 };
			return NULL;
		}
		s->last_used = now;
		return s;
	}
	return NULL;
}

bool accounts_find_session(accounts_t *a, const char *id, web_session_t *ret)
{
	if (!id || strlen(id) != SESSION_TOKEN_LEN)
		return false;
	pthread_mutex_lock(&a->lock);
	web_session_t *s = find_locked(a, id);
	if (s)
		*ret = *s;
	pthread_mutex_unlock(&a->lock);
	return s != NULL;
}

/* A free slot, else the one unused the longest (its browser logs in again). */
static web_session_t *slot_locked(accounts_t *a)
{
	web_session_t *oldest = &a->sessions[0];
	for (size_t i = 0; i < MAX_SESSIONS; i++) {
		if (!a->sessions[i].id[0])
			return &a->sessions[i];
		if (a->sessions[i].last_used < oldest->last_used)
			oldest = &a->sessions[i];
	}
	return oldest;
}

static int new_session_locked(accounts_t *a, const char *user, enum web_role role, web_session_t *ret)
{
	web_session_t s = { .role = role, .last_used = mono_s() };
	snprintf(s.user, sizeof s.user, "%s", user);
	int r = random_token(s.id);
	if (r == 0)
		r = random_token(s.csrf);
	if (r < 0)
		return r;
	*slot_locked(a) = s;
	*ret = s;
	return 0;
}

int accounts_new_session(accounts_t *a, web_session_t *ret)
{
	pthread_mutex_lock(&a->lock);
	int r = new_session_locked(a, a->required ? "" : "anonymous", a->required ? ROLE_NONE : a->anonymous_role, ret);
	pthread_mutex_unlock(&a->lock);
	return r;
}

void accounts_end_session(accounts_t *a, const char *id)
{
	if (!id)
		return;
	pthread_mutex_lock(&a->lock);
	web_session_t *s = find_locked(a, id);
	if (s)
		*s = (web_session_t){ 0 };
	pthread_mutex_unlock(&a->lock);
}

static login_failures_t *failures_locked(accounts_t *a, const char *kind, const char *what, bool create)
{
	char key[sizeof a->failures[0].key];
	snprintf(key, sizeof key, "%s:%s", kind, what);
	time_t now = mono_s();
	login_failures_t *free_slot = NULL;
	for (size_t i = 0; i < LOGIN_TRACKED; i++) {
		login_failures_t *f = &a->failures[i];
		if (f->key[0] && now - f->window_start >= LOGIN_WINDOW_S)
			*f = (login_failures_t){ 0 };
		if (f->key[0] && !strcmp(f->key, key))
			return f;
		if (!f->key[0] && !free_slot)
			free_slot = f;
	}
	if (!create)
		return NULL;
	/* A full table (a flood from many addresses) starts over rather than
	 * letting anyone through unchecked: the oldest window goes. */
	if (!free_slot) {
		free_slot = &a->failures[0];
		for (size_t i = 1; i < LOGIN_TRACKED; i++)
			if (a->failures[i].window_start < free_slot->window_start)
				free_slot = &a->failures[i];
	}
	*free_slot = (login_failures_t){ .window_start = now };
	snprintf(free_slot->key, sizeof free_slot->key, "%s", key);
	return free_slot;
}

/* Seconds until logins from addr or for name may be tried again; 0 now. */
static int blocked_for_locked(accounts_t *a, const char *addr, const char *name)
{
	int wait = 0;
	login_failures_t *f[2] = { failures_locked(a, "addr", addr, false), failures_locked(a, "user", name, false) };
	for (size_t i = 0; i < 2; i++)
		if (f[i] && f[i]->count >= LOGIN_MAX_FAILURES)
			wait = MAX(wait, (int)(f[i]->window_start + LOGIN_WINDOW_S - mono_s()));
	return wait;
}

static bool password_matches(const char *hash, const char *password)
{
	struct crypt_data data = { 0 };
	const char *out = crypt_r(password, hash, &data);
	return out && out[0] != '*' && token_equal(out, hash);
}

int accounts_login(accounts_t *a, const char *old_id, const char *addr, const char *name, const char *password,
		   web_session_t *ret, int *retry_after_s)
{
	*retry_after_s = 0;
	pthread_mutex_lock(&a->lock);
	int wait = blocked_for_locked(a, addr, name);
	const web_user_t *user = NULL;
	for (size_t i = 0; i < a->n_users; i++)
		if (!strcmp(a->users[i].name, name))
			user = &a->users[i];
	/* Hashing takes the same time for an unknown name as for a known one. */
	const char *hash = user ? user->hash : a->n_users ? a->users[0].hash : "$y$j9T$none$";
	_cleanup_free_ char *hash_copy = strdup(hash);
	pthread_mutex_unlock(&a->lock);
	if (wait > 0) {
		*retry_after_s = wait;
		return -EAGAIN;
	}
	if (!hash_copy)
		return -ENOMEM;
	/* The slow hash runs unlocked: other browsers go on meanwhile. */
	bool ok = password_matches(hash_copy, password) && user;
	pthread_mutex_lock(&a->lock);
	int r;
	if (!ok) {
		failures_locked(a, "addr", addr, true)->count++;
		failures_locked(a, "user", name, true)->count++;
		r = -EACCES;
	} else {
		web_session_t *old = old_id ? find_locked(a, old_id) : NULL;
		if (old)
			*old = (web_session_t){ 0 };
		r = new_session_locked(a, user->name, user->role, ret);
	}
	pthread_mutex_unlock(&a->lock);
	return r;
}

int accounts_hash_password(const char *password, char **ret)
{
	char salt[CRYPT_GENSALT_OUTPUT_SIZE];
	if (!crypt_gensalt_rn("$y$", 0, NULL, 0, salt, sizeof salt))
		return negative_errno();
	struct crypt_data data = { 0 };
	const char *out = crypt_r(password, salt, &data);
	if (!out || out[0] == '*')
		return negative_errno();
	*ret = strdup(out);
	return *ret ? 0 : -ENOMEM;
}
