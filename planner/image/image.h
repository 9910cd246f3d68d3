/*
 * image.h — decoding untrusted images into linear luminance, and writing
 * preview PNGs: the C face of planner/image_oiio.cpp, the one translation
 * unit that includes OpenImageIO.
 *
 * An image reaches the planner as a path (`pitmill plan`), an open file
 * descriptor or a buffer of bytes (the daemon passes both over its socket),
 * so every source is accepted and treated as hostile. A path that is not a
 * regular file (a FIFO, `<(cat img.png)`, /dev/zero) and a descriptor are
 * streams: their first bytes must carry an image format's signature, and
 * they are read into memory only up to a cap that the pixel limit sets
 * (8 bytes a value, the widest sample any format stores, plus 1 MiB of
 * headers), so /dev/zero is refused at its first bytes and an endless
 * stream at the cap; a directory is named as one. The header is read
 * first and width x height x channels is checked against a cap before a
 * single pixel buffer is allocated (OpenImageIO's own limit does not guard
 * every format), decoding goes a band of scanlines at a time, and every
 * failure of the decoder — including a C++ exception — becomes a message.
 *
 * What comes out is linear luminance (relative reflectance, 0 = black,
 * 1 = white): 8- and 16-bit data are sRGB-encoded unless the file says it
 * is linear (or carries its own gamma), float data are linear; colour is
 * reduced with the Rec. 709 luminance weights after linearisation; an
 * alpha channel is composited onto white, because a transparent part of
 * an image shows the bare, undrilled plate. Optionally the image is
 * box-filtered down by an integer factor while it is read, so a huge
 * image never exists at full size in memory.
 */
#ifndef PITMILL_PLANNER_IMAGE_H
#define PITMILL_PLANNER_IMAGE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#include "planner/image/raster.h" /* a C header without its own extern "C" */

#define IMAGE_DEFAULT_MAX_PIXELS 100000000ull      /* width x height x channels */
#define IMAGE_DEFAULT_MAX_BYTES (1024ull << 20)    /* bytes read from a descriptor */

/* Exactly one of path, fd (>= 0) or data is used, in that order. */
typedef struct image_source {
	const char *path;
	int fd;
	const void *data;
	size_t size;
	const char *name;  /* how messages call the image (default: the path, or "image") */
} image_source_t;

typedef struct image_limits {
	uint64_t max_pixels;        /* cap on width x height x channels; 0: IMAGE_DEFAULT_MAX_PIXELS */
	uint64_t max_bytes;         /* cap on a stream's size; 0: IMAGE_DEFAULT_MAX_BYTES */
	uint64_t max_out_pixels;    /* reduce by an integer box factor to at most this many; 0: never */
	const char *raise_hint;     /* how the caller's user raises max_pixels ("--max-pixels N"); NULL: none */
	/* called after every band of rows decoded (a huge image takes a while); may be NULL */
	void (*progress)(void *userdata, uint64_t rows_done, uint64_t rows);
	void *progress_userdata;
} image_limits_t;

typedef struct image_info {
	size_t width, height, channels;  /* as stored in the file */
	char format[32];                 /* the decoder's format name ("png", "openexr", ...) */
	char encoding[32];               /* how values were linearised: "sRGB", "linear", "gamma 2.2" */
	unsigned reduction;              /* the box factor applied while reading (1: none) */
	int alpha;                       /* 1 if an alpha channel was composited onto white */
} image_info_t;

/* Decodes subimage 0 of `src` into `out` (one float per pixel, linear
 * luminance; out->sx = sy = 1 pixel, x0 = 0, y1 = height). `info` may be
 * NULL. Errors: -EINVAL (not an image, corrupt, truncated), -EFBIG (over a
 * cap), -ENOMEM, or the errno of a failed read; err names the image and
 * says what was wrong. */
int image_load_luminance(const image_source_t *src, const image_limits_t *limits, raster_t *out,
			 image_info_t *info, char *err, size_t errsz);

/* The same, and into `clipped` (if not NULL; the same size as `out`) the
 * fraction of each output pixel's source pixels with any colour channel
 * at its format's top code (255 of 8 bits, 65535 of 16): clipping that
 * luminance hides when only one or two channels hit it. Float data are
 * never clipped. */
int image_load_luminance_clipped(const image_source_t *src, const image_limits_t *limits, raster_t *out,
				 raster_t *clipped, image_info_t *info, char *err, size_t errsz);

/* Writes `width` x `height` linear values in [0, 1] (`channels` = 1 grey or
 * 3 RGB, interleaved) as an 8-bit sRGB-encoded image, atomically. `format`
 * is "png" (previews), "jpg" or "bmp" (the tests make files to break with
 * them); OpenImageIO 2.4's TIFF writer cannot write to memory, so it and
 * other formats are refused with -EINVAL. */
int image_write_8bit(const char *path, const char *format, const float *linear, size_t width, size_t height,
		     size_t channels, char *err, size_t errsz);
static inline int image_write_png(const char *path, const float *linear, size_t width, size_t height,
				  size_t channels, char *err, size_t errsz)
{
	return image_write_8bit(path, "png", linear, width, height, channels, err, errsz);
}

/* The sRGB transfer function (IEC 61966-2-1) and its inverse, on [0, 1]. */
double srgb_to_linear(double encoded);
double linear_to_srgb(double linear);

#ifdef __cplusplus
}
#endif

#endif
