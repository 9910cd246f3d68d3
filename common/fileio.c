/*
 * fileio.c — see fileio.h.
 */
#include "common/fileio.h"
#include "common/macro.h"

#include <fcntl.h>
#include <libgen.h>
#include <limits.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int read_fd_full(int fd, size_t max, char **ret, size_t *ret_len)
{
	size_t cap = 4096, len = 0;
	_cleanup_free_ char *buf = malloc(cap + 1);
	if (!buf)
		return -ENOMEM;
	for (;;) {
		if (len == cap) {
			if (cap > max)
				return -EFBIG;
			cap = MIN(cap * 2, max + 1);
			char *n = realloc(buf, cap + 1);
			if (!n)
				return -ENOMEM;
			buf = n;
		}
		ssize_t k = read(fd, buf + len, cap - len);
		if (k < 0) {
			if (errno == EINTR)
				continue;
			return negative_errno();
		}
		if (k == 0)
			break;
		len += (size_t)k;
		if (len > max)
			return -EFBIG;
	}
	buf[len] = 0;
	*ret = TAKE_PTR(buf);
	if (ret_len)
		*ret_len = len;
	return 0;
}

int read_file_full(const char *path, size_t max, char **ret, size_t *ret_len)
{
	_cleanup_close_ int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return negative_errno();
	return read_fd_full(fd, max, ret, ret_len);
}

int fsync_parent_dir(const char *path)
{
	char copy[PATH_MAX];
	if (strlen(path) >= sizeof copy)
		return -ENAMETOOLONG;
	strcpy(copy, path);
	_cleanup_close_ int dfd = open(dirname(copy), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
	if (dfd < 0)
		return negative_errno();
	return fsync(dfd) < 0 ? negative_errno() : 0;
}

static int write_all(int fd, const void *data, size_t len)
{
	const char *p = data;
	while (len > 0) {
		ssize_t k = write(fd, p, len);
		if (k < 0) {
			if (errno == EINTR)
				continue;
			return negative_errno();
		}
		p += k;
		len -= (size_t)k;
	}
	return 0;
}

int write_file_temp(const char *path, const void *data, size_t len, int mode, char *tmp, size_t tmpsz)
{
	if (snprintf(tmp, tmpsz, "%s.tmpXXXXXX", path) >= (int)tmpsz)
		return -ENAMETOOLONG;
	_cleanup_close_ int fd = mkostemp(tmp, O_CLOEXEC);
	if (fd < 0)
		return negative_errno();
	int r = write_all(fd, data, len);
	if (r >= 0 && fchmod(fd, (mode_t)mode) < 0)
		r = negative_errno();
	if (r >= 0 && fdatasync(fd) < 0)
		r = negative_errno();
	if (r < 0)
		unlink(tmp);
	return r;
}

int write_file_atomic(const char *path, const void *data, size_t len, int mode)
{
	char tmp[PATH_MAX];
	int r = write_file_temp(path, data, len, mode, tmp, sizeof tmp);
	if (r < 0)
		return r;
	if (rename(tmp, path) < 0) {
		r = negative_errno();
		unlink(tmp);
		return r;
	}
	return fsync_parent_dir(path);
}

/* The folder `path` lies in ("." for a bare name). */
static int folder_of(const char *path, char *out, size_t outsz)
{
	char copy[PATH_MAX];
	if (strlen(path) >= sizeof copy)
		return -ENAMETOOLONG;
	strcpy(copy, path);
	return snprintf(out, outsz, "%s", dirname(copy)) >= (int)outsz ? -ENAMETOOLONG : 0;
}

int resolve_output_path(const char *path, char *out, size_t outsz)
{
	char cur[PATH_MAX];
	if (snprintf(cur, sizeof cur, "%s", path) >= (int)sizeof cur)
		return -ENAMETOOLONG;
	for (int hop = 0; hop < 40; hop++) {
		char link[PATH_MAX], dir[PATH_MAX];
		ssize_t k = readlink(cur, link, sizeof link - 1);
		if (k < 0) {
			/* not a link (EINVAL) or not there yet (ENOENT): this is the file */
			if (errno != EINVAL && errno != ENOENT)
				return negative_errno();
			return snprintf(out, outsz, "%s", cur) >= (int)outsz ? -ENAMETOOLONG : 0;
		}
		link[k] = 0;
		int r = folder_of(cur, dir, sizeof dir);
		if (r < 0)
			return r;
		if (link[0] == '/' ? snprintf(cur, sizeof cur, "%s", link) >= (int)sizeof cur
				   : snprintf(cur, sizeof cur, "%s/%s", dir, link) >= (int)sizeof cur)
			return -ENAMETOOLONG;
	}
	return -ELOOP;
}

static const char *file_kind(mode_t mode)
{
	return S_ISCHR(mode) ? "character device" : S_ISBLK(mode) ? "block device" : S_ISFIFO(mode) ? "FIFO"
	       : S_ISSOCK(mode) ? "socket" : "special file";
}

/* -EISDIR or -EPERM for what write_output_file() will not replace, else 0. */
static int replaceable(const struct stat *st)
{
	return S_ISDIR(st->st_mode) ? -EISDIR : S_ISREG(st->st_mode) ? 0 : -EPERM;
}

int write_output_file(const char *path, const void *data, size_t len, int mode)
{
	if (!strcmp(path, "-"))
		return write_all(STDOUT_FILENO, data, len);
	char real[PATH_MAX];
	int r = resolve_output_path(path, real, sizeof real);
	if (r < 0)
		return r;
	struct stat st;
	if (stat(real, &st) == 0 && (r = replaceable(&st)) < 0)
		return r;
	return write_file_atomic(real, data, len, mode);
}

#define check_failed(err, errsz, code, ...) (snprintf(err, errsz, __VA_ARGS__), (code))

int output_path_check(const char *path, char *err, size_t errsz)
{
	if (!strcmp(path, "-"))
		return 0;
	if (!path[0])
		return check_failed(err, errsz, -EINVAL, "an empty output file name; name a file, or - for standard output");
	char real[PATH_MAX], folder[PATH_MAX], via[PATH_MAX + 32] = "";
	int r = resolve_output_path(path, real, sizeof real);
	if (r < 0)
		return check_failed(err, errsz, r, "%s: cannot follow this output's links: %s", path, strerror(-r));
	if (strcmp(real, path))
		snprintf(via, sizeof via, " (a link to %s)", real);
	struct stat st;
	if (stat(real, &st) == 0) {
		r = replaceable(&st);
		if (r == -EISDIR)
			return check_failed(err, errsz, r, "%s%s is a directory: name a file to write inside it", path, via);
		if (r < 0)
			return check_failed(err, errsz, r, "%s%s is a %s, not a regular file: outputs are written whole and "
					    "never replace one; name a regular file, or - for standard output", path, via,
					    file_kind(st.st_mode));
	} else if (errno != ENOENT) {
		return check_failed(err, errsz, negative_errno(), "%s%s: %s", path, via, strerror(errno));
	}
	if ((r = folder_of(real, folder, sizeof folder)) < 0)
		return check_failed(err, errsz, r, "%s: %s", path, strerror(-r));
	if (stat(folder, &st) < 0)
		return check_failed(err, errsz, negative_errno(), "%s%s: its folder %s %s; create it first or name "
				    "another", path, via, folder, errno == ENOENT ? "does not exist" : strerror(errno));
	if (!S_ISDIR(st.st_mode))
		return check_failed(err, errsz, -ENOTDIR, "%s%s: %s is not a folder", path, via, folder);
	/* the atomic write creates a temporary file beside the output and renames it */
	if (access(folder, W_OK | X_OK) < 0)
		return check_failed(err, errsz, negative_errno(), "%s%s: cannot create files in %s (%s); name a file "
				    "in a folder you may write", path, via, folder, strerror(errno));
	return 0;
}

int output_paths_check(const char *const *paths, size_t n, char *err, size_t errsz)
{
	for (size_t i = 0; i < n; i++) {
		if (!paths[i])
			continue;
		int r = output_path_check(paths[i], err, errsz);
		if (r < 0)
			return r;
		char a[PATH_MAX], b[PATH_MAX];
		for (size_t k = 0; k < i; k++) {
			if (!paths[k])
				continue;
			bool same = !strcmp(paths[i], "-") || !strcmp(paths[k], "-")
					    ? !strcmp(paths[i], paths[k])
					    : resolve_output_path(paths[i], a, sizeof a) >= 0 &&
						      resolve_output_path(paths[k], b, sizeof b) >= 0 && !strcmp(a, b);
			if (same)
				return check_failed(err, errsz, -EINVAL, "%s is given for two outputs; each needs its own%s",
						    paths[i], strcmp(paths[i], "-") ? " file" : " (only one may be - for "
						    "standard output)");
		}
	}
	return 0;
}
