/*
 * accounts.h — who is using the console: users, sessions, CSRF tokens and
 * the brake on guessing passwords.
 *
 * The users file (--users) has one account a line,
 *
 *     NAME:ROLE:HASH        # ROLE is viewer, submit or operator
 *
 * where HASH is a crypt(3) hash (yescrypt, "$y$...", from libxcrypt;
 * `pitmill-web --hash-password` makes one). `#` starts a comment. Without a
 * users file (allowed only on a loopback listener) every browser is the
 * anonymous user with --anonymous-role.
 *
 * The roles map onto the daemon's (docs/protocol.md, *Access*): viewer
 * reads (status, jobs, previews, the event stream); submit also submits;
 * operator also holds, resumes, cancels, approves, moves and drives the
 * machine. pitmill-web's own connection to the daemon must have the roles
 * its users are given: the daemon has the last word and refuses what that
 * connection may not do.
 *
 * A session is a random 256-bit id in an HttpOnly, SameSite=Strict cookie
 * and a second random token the page must send back in X-CSRF-Token with
 * every request that changes anything; login replaces the session (a new
 * id: a planted cookie never becomes a logged-in one). Failed logins are
 * counted per client address and per user name: after LOGIN_MAX_FAILURES
 * in LOGIN_WINDOW_S, logins from that address or for that name are refused
 * until the window has passed.
 */
#ifndef PITMILL_WEB_ACCOUNTS_H
#define PITMILL_WEB_ACCOUNTS_H

#include <pthread.h>
#include <stdbool.h>
#include <stddef.h>
#include <time.h>

enum web_role { ROLE_NONE, ROLE_VIEWER, ROLE_SUBMIT, ROLE_OPERATOR };

const char *web_role_name(enum web_role role);
/* -EINVAL for anything but viewer, submit, operator. */
int web_role_from_name(const char *name, enum web_role *ret);

#define SESSION_TOKEN_LEN 64      /* hex digits of 32 random bytes */
#define MAX_SESSIONS 256
#define SESSION_IDLE_S (12 * 3600)
#define LOGIN_MAX_FAILURES 5
#define LOGIN_WINDOW_S 300
#define LOGIN_TRACKED 128

typedef struct web_user {
	char *name;
	char *hash;
	enum web_role role;
} web_user_t;

typedef struct web_session {
	char id[SESSION_TOKEN_LEN + 1];
	char csrf[SESSION_TOKEN_LEN + 1];
	char user[64];            /* "" until logged in (with accounts) */
	enum web_role role;
	time_t last_used;         /* CLOCK_MONOTONIC seconds */
} web_session_t;

typedef struct login_failures {
	char key[80];             /* "addr:..." or "user:..." */
	unsigned count;
	time_t window_start;
} login_failures_t;

typedef struct accounts {
	web_user_t *users;
	size_t n_users;
	bool required;            /* a users file was given: no anonymous access */
	enum web_role anonymous_role;
	pthread_mutex_t lock;
	web_session_t sessions[MAX_SESSIONS];
	login_failures_t failures[LOGIN_TRACKED];
} accounts_t;

/* Reads the users file (path NULL: no accounts). On a bad line prints
 * "FILE:LINE: what is wrong" and returns -EINVAL. */
int accounts_load(accounts_t *a, const char *path, enum web_role anonymous_role);
void accounts_free(accounts_t *a);

/* The session with this cookie value, copied into *ret (false if none or
 * expired; it is then forgotten). */
bool accounts_find_session(accounts_t *a, const char *id, web_session_t *ret);
/* A new session: anonymous (with accounts: not logged in, role none).
 * Returns 0, or -ENOMEM/-EIO. */
int accounts_new_session(accounts_t *a, web_session_t *ret);
void accounts_end_session(accounts_t *a, const char *id);

/* Checks name and password for a login from addr. 0 with *ret the new
 * logged-in session (the old one, old_id, is ended); -EACCES for a wrong
 * name or password; -EAGAIN when this address or name has failed too often
 * (*retry_after_s says how long to wait). */
int accounts_login(accounts_t *a, const char *old_id, const char *addr, const char *name, const char *password,
		   web_session_t *ret, int *retry_after_s);

/* Constant-time comparison of two NUL-terminated tokens. */
bool token_equal(const char *a, const char *b);

/* A yescrypt hash of password (malloc'd), for --hash-password. */
int accounts_hash_password(const char *password, char **ret);

#endif
