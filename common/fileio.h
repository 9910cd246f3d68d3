/*
 * fileio.h — reading whole files and writing them so a crash never leaves
 * half of one behind.
 *
 * A state file that the daemon or a tool writes is written atomically: into
 * a temporary file in the same directory, fsync'd, renamed over the target,
 * and the directory fsync'd, so after power loss either the old or the new
 * content is there, never a mixture or an empty file.
 */
#ifndef PITMILL_COMMON_FILEIO_H
#define PITMILL_COMMON_FILEIO_H

#include <stddef.h>

/* Reads at most `max` bytes of `path` into a NUL-terminated malloc'd buffer.
 * -EFBIG if the file is larger than `max`. */
int read_file_full(const char *path, size_t max, char **ret, size_t *ret_len);
/* Same for an already open descriptor (read from its current offset). */
int read_fd_full(int fd, size_t max, char **ret, size_t *ret_len);
/* Writes `len` bytes to `path` atomically with the given mode. */
int write_file_atomic(const char *path, const void *data, size_t len, int mode);
/* The first half of write_file_atomic: the data in a synced temporary file
 * beside `path` (its name into tmp), for a caller that renames it and
 * syncs the directory itself — once for many files. */
int write_file_temp(const char *path, const void *data, size_t len, int mode, char *tmp, size_t tmpsz);
/* fsync()s the directory that holds `path`. */
int fsync_parent_dir(const char *path);

#endif
