/*
 * fileio.h — reading whole files and writing them so a crash never leaves
 * half of one behind.
 *
 * A state file that the daemon or a tool writes is written atomically: into
 * a temporary file in the same directory, fsync'd, renamed over the target,
 * and the directory fsync'd, so after power loss either the old or the new
 * content is there, never a mixture or an empty file.
 *
 * An output a person names is hostile ground: it may be a symlink, a
 * device, a FIFO or a directory. A rename over any of those would replace
 * it (as root, /dev/null itself) rather than write to it, so only regular
 * files are written atomically: a symlink is followed and its target
 * replaced, in the target's own folder; "-" is standard output; anything
 * else is refused. output_path_check() says so by name before a command
 * starts its work, so a run is never wasted on an output it cannot write.
 */
#ifndef PITMILL_COMMON_FILEIO_H
#define PITMILL_COMMON_FILEIO_H

#include <stddef.h>

/* Reads at most `max` bytes of `path` into a NUL-terminated malloc'd buffer.
 * -EFBIG if the file is larger than `max`. */
int read_file_full(const char *path, size_t max, char **ret, size_t *ret_len);
/* Same for an already open descriptor (read from its current offset). */
int read_fd_full(int fd, size_t max, char **ret, size_t *ret_len);
/* Writes `len` bytes to `path` atomically with the given mode. The daemon's
 * own state files: whatever is at `path`, a symlink included, is replaced. */
int write_file_atomic(const char *path, const void *data, size_t len, int mode);
/* The first half of write_file_atomic: the data in a synced temporary file
 * beside `path` (its name into tmp), for a caller that renames it and
 * syncs the directory itself — once for many files. */
int write_file_temp(const char *path, const void *data, size_t len, int mode, char *tmp, size_t tmpsz);
/* An output a person named: "-" writes to standard output; a symlink is
 * followed and its target replaced atomically in the target's folder;
 * -EISDIR for a directory, -EPERM for another non-regular file (device,
 * FIFO, socket), which is never replaced. */
int write_output_file(const char *path, const void *data, size_t len, int mode);
/* Follows symlinks from `path` (at most 40) to the file they end at, which
 * need not exist: a relative link is read from the link's own folder. */
int resolve_output_path(const char *path, char *out, size_t outsz);
/* Whether write_file_atomic(path) can work: "-", or a regular file (after
 * symlinks) or a new name in an existing folder, where this process may
 * create and rename files. 0, or a negative errno with a sentence in err
 * naming the path, what it is and what to do. */
int output_path_check(const char *path, char *err, size_t errsz);
/* output_path_check() for each of n paths (NULL entries skipped), and no
 * two of them the same file or both standard output. */
int output_paths_check(const char *const *paths, size_t n, char *err, size_t errsz);
/* fsync()s the directory that holds `path`. */
int fsync_parent_dir(const char *path);

#endif
