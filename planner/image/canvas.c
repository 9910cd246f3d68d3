/*
 * canvas.c — drawing primitives for diagrams (canvas.h).
 *
 * Shapes are anti-aliased by coverage estimated from the distance of each
 * pixel centre to the shape's edge (a one-pixel linear ramp), which is
 * enough for plots and sheets and needs no supersampling.
 */
#include "planner/image/canvas.h"
#include "planner/image/image.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

int canvas_alloc(canvas_t *c, size_t width, size_t height, colour_t background)
{
	c->width = width;
	c->height = height;
	c->rgb = malloc(width * height * 3 * sizeof *c->rgb);
	if (!c->rgb)
		return -ENOMEM;
	for (size_t p = 0; p < width * height; p++) {
		c->rgb[3 * p] = background.r;
		c->rgb[3 * p + 1] = background.g;
		c->rgb[3 * p + 2] = background.b;
	}
	return 0;
}

void canvas_free(canvas_t *c)
{
	free(c->rgb);
	c->rgb = NULL;
	c->width = c->height = 0;
}

/* Blends `col` into pixel (i, j) with weight `a` in [0, 1]. */
static void blend(canvas_t *c, long i, long j, double a, colour_t col)
{
	if (i < 0 || j < 0 || (size_t)i >= c->width || (size_t)j >= c->height || !(a > 0))
		return;
	a = MIN(a, 1.0);
	float *p = &c->rgb[((size_t)j * c->width + (size_t)i) * 3];
	p[0] = (float)((1 - a) * p[0] + a * col.r);
	p[1] = (float)((1 - a) * p[1] + a * col.g);
	p[2] = (float)((1 - a) * p[2] + a * col.b);
}

void canvas_fill_rect(canvas_t *c, double x0, double y0, double x1, double y1, colour_t col)
{
	for (long j = (long)floor(MIN(y0, y1)); j < (long)ceil(MAX(y0, y1)); j++)
		for (long i = (long)floor(MIN(x0, x1)); i < (long)ceil(MAX(x0, x1)); i++) {
			double cover_x = MIN(i + 1.0, MAX(x0, x1)) - MAX((double)i, MIN(x0, x1));
			double cover_y = MIN(j + 1.0, MAX(y0, y1)) - MAX((double)j, MIN(y0, y1));
			blend(c, i, j, cover_x * cover_y, col);
		}
}

void canvas_line(canvas_t *c, double x0, double y0, double x1, double y1, double width, colour_t col)
{
	double dx = x1 - x0, dy = y1 - y0, len2 = dx * dx + dy * dy, half = width / 2;
	long i0 = (long)floor(MIN(x0, x1) - half - 1), i1 = (long)ceil(MAX(x0, x1) + half + 1);
	long j0 = (long)floor(MIN(y0, y1) - half - 1), j1 = (long)ceil(MAX(y0, y1) + half + 1);
	for (long j = j0; j <= j1; j++)
		for (long i = i0; i <= i1; i++) {
			double px = i + 0.5 - x0, py = j + 0.5 - y0;
			double t = len2 > 0 ? CLAMP((px * dx + py * dy) / len2, 0.0, 1.0) : 0;
			double d = hypot(px - t * dx, py - t * dy);
			blend(c, i, j, half + 0.5 - d, col);
		}
}

void canvas_disc(canvas_t *c, double x, double y, double radius, colour_t col)
{
	for (long j = (long)floor(y - radius - 1); j <= (long)ceil(y + radius + 1); j++)
		for (long i = (long)floor(x - radius - 1); i <= (long)ceil(x + radius + 1); i++)
			blend(c, i, j, radius + 0.5 - hypot(i + 0.5 - x, j + 0.5 - y), col);
}

/* 3x5 glyphs, one row per 3-bit number (bit 2 = left column). */
static const struct glyph {
	char ch;
	unsigned char rows[5];
} font[] = {
	{ '0', { 7, 5, 5, 5, 7 } }, { '1', { 2, 6, 2, 2, 7 } }, { '2', { 7, 1, 7, 4, 7 } },
	{ '3', { 7, 1, 7, 1, 7 } }, { '4', { 5, 5, 7, 1, 1 } }, { '5', { 7, 4, 7, 1, 7 } },
	{ '6', { 7, 4, 7, 5, 7 } }, { '7', { 7, 1, 1, 1, 1 } }, { '8', { 7, 5, 7, 5, 7 } },
	{ '9', { 7, 5, 7, 1, 7 } }, { '.', { 0, 0, 0, 0, 2 } }, { '-', { 0, 0, 7, 0, 0 } },
	{ ':', { 0, 2, 0, 2, 0 } }, { '/', { 1, 1, 2, 4, 4 } }, { 'a', { 0, 6, 3, 5, 7 } },
	{ 'd', { 1, 1, 7, 5, 7 } }, { 'e', { 0, 7, 7, 4, 7 } }, { 'l', { 6, 2, 2, 2, 7 } },
	{ 'm', { 0, 5, 7, 7, 5 } }, { 'p', { 0, 7, 5, 7, 4 } }, { 't', { 2, 7, 2, 2, 3 } },
	{ 'h', { 4, 4, 7, 5, 5 } }, { 'b', { 4, 4, 7, 5, 7 } }, { 'o', { 0, 7, 5, 5, 7 } },
	{ 'i', { 2, 0, 2, 2, 2 } }, { 'r', { 0, 7, 4, 4, 4 } }, { 'n', { 0, 7, 5, 5, 5 } },
	{ 's', { 0, 7, 6, 3, 7 } }, { 'u', { 0, 5, 5, 5, 7 } }, { 'c', { 0, 7, 4, 4, 7 } },
	{ 'f', { 3, 2, 7, 2, 2 } }, { 'w', { 0, 5, 7, 7, 7 } }, { 'x', { 0, 5, 2, 2, 5 } },
	{ 'y', { 0, 5, 7, 1, 7 } }, { 'g', { 0, 7, 5, 7, 3 } }, { 'k', { 4, 5, 6, 5, 5 } },
	{ 'v', { 0, 5, 5, 5, 2 } }, { 'z', { 0, 7, 1, 4, 7 } }, { 'q', { 0, 7, 5, 7, 1 } },
	{ 'j', { 1, 0, 1, 5, 7 } }, { '(', { 1, 2, 2, 2, 1 } }, { ')', { 4, 2, 2, 2, 4 } },
	{ '=', { 0, 7, 0, 7, 0 } }, { '_', { 0, 0, 0, 0, 7 } },
};

static const struct glyph *glyph_of(char ch)
{
	if (ch >= 'A' && ch <= 'Z')
		ch = (char)(ch - 'A' + 'a');
	for (size_t g = 0; g < ARRAY_SIZE(font); g++)
		if (font[g].ch == ch)
			return &font[g];
	return NULL;
}

double canvas_text_width(unsigned scale, const char *text)
{
	size_t n = strlen(text);
	return n ? (double)(4 * n - 1) * scale : 0;
}

double canvas_text(canvas_t *c, double x, double y, unsigned scale, colour_t col, const char *text)
{
	for (const char *s = text; *s; s++) {
		const struct glyph *g = glyph_of(*s);
		double gx = x + (double)(4 * (size_t)(s - text)) * scale;
		for (int row = 0; g && row < 5; row++)
			for (int bit = 0; bit < 3; bit++)
				if (g->rows[row] & (4 >> bit))
					canvas_fill_rect(c, gx + bit * scale, y + row * scale, gx + (bit + 1) * scale,
							 y + (row + 1) * scale, col);
	}
	return canvas_text_width(scale, text);
}

int canvas_write_png(const canvas_t *c, const char *path, char *err, size_t errsz)
{
	return image_write_png(path, c->rgb, c->width, c->height, 3, err, errsz);
}
