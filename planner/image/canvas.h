/*
 * canvas.h — a small RGB raster to draw diagrams into (the calibration
 * sheet and plot), written through image_write_png().
 *
 * Colours are linear RGB in [0, 1], as the PNG writer expects. Text is a
 * 3x5 pixel font of the characters a diagram label needs (digits, '.',
 * '-', ' ' and a few letters), scaled up by an integer factor.
 */
#ifndef PITMILL_PLANNER_CANVAS_H
#define PITMILL_PLANNER_CANVAS_H

#include <stddef.h>

typedef struct canvas {
	size_t width, height;
	float *rgb;   /* width * height * 3, row 0 at the top */
} canvas_t;

typedef struct colour {
	float r, g, b;
} colour_t;

int canvas_alloc(canvas_t *c, size_t width, size_t height, colour_t background);
void canvas_free(canvas_t *c);
static inline void canvas_freep(canvas_t *c) { canvas_free(c); }
#define _cleanup_canvas_ __attribute__((cleanup(canvas_freep)))

/* Coordinates are pixels (x right, y down); shapes are clipped. */
void canvas_fill_rect(canvas_t *c, double x0, double y0, double x1, double y1, colour_t col);
void canvas_line(canvas_t *c, double x0, double y0, double x1, double y1, double width, colour_t col);
void canvas_disc(canvas_t *c, double x, double y, double radius, colour_t col);
/* Text with its top-left corner at (x, y), each font pixel `scale` pixels;
 * characters outside the font are drawn as blanks. Returns the width drawn. */
double canvas_text(canvas_t *c, double x, double y, unsigned scale, colour_t col, const char *text);
double canvas_text_width(unsigned scale, const char *text);

int canvas_write_png(const canvas_t *c, const char *path, char *err, size_t errsz);

#endif
