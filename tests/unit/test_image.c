/*
 * test_image.c — decoding images into linear luminance (planner/image.h).
 *
 * The test files are crafted here byte by byte (PNG with stored deflate
 * blocks, PGM, PFM), so each one is exactly the case it claims to be: a
 * 16-bit PNG that says gAMA 1.0, a header that promises 400 Mpixel, a PNG
 * cut off inside its pixel data, one whose data fail their checksum. Every
 * malformed file is tried through all three sources (path, descriptor,
 * memory) and the process must stay small throughout.
 */
#include "common/macro.h"
#include "planner/image/image.h"
#include "tests/harness.h"

#include <fcntl.h>
#include <stdint.h>
#include <stdlib.h>
#include <sys/resource.h>
#include <unistd.h>

/* ------------------------------------------------------------ file crafting */

typedef struct bytes {
	unsigned char *p;
	size_t n, cap;
} bytes_t;

static void put(bytes_t *b, const void *data, size_t n)
{
	if (b->n + n > b->cap) {
		b->cap = (b->n + n) * 2 + 64;
		b->p = realloc(b->p, b->cap);
	}
	memcpy(b->p + b->n, data, n);
	b->n += n;
}

static void put_be32(bytes_t *b, uint32_t v)
{
	unsigned char q[4] = { v >> 24, v >> 16, v >> 8, v };
	put(b, q, 4);
}

static uint32_t crc32_of(const unsigned char *p, size_t n)
{
	uint32_t c = 0xffffffffu;
	for (size_t i = 0; i < n; i++) {
		c ^= p[i];
		for (int k = 0; k < 8; k++)
			c = c & 1 ? 0xedb88320u ^ (c >> 1) : c >> 1;
	}
	return c ^ 0xffffffffu;
}

static void put_chunk(bytes_t *b, const char *type, const unsigned char *data, size_t n)
{
	bytes_t body = { 0 };
	put(&body, type, 4);
	if (n)
		put(&body, data, n);
	put_be32(b, (uint32_t)n);
	put(b, body.p, body.n);
	put_be32(b, crc32_of(body.p, body.n));
	free(body.p);
}

/* A PNG of `w` x `h` with the given bit depth and colour type whose rows
 * (without filter bytes) are `raw`; gamma_1e5 > 0 adds a gAMA chunk.
 * `claim_w`/`claim_h` (if non-zero) are written into IHDR instead. */
static bytes_t make_png(uint32_t w, uint32_t h, int depth, int colour_type, const unsigned char *raw,
			uint32_t gamma_1e5, uint32_t claim_w, uint32_t claim_h)
{
	static const int channels_of[] = { 1, 0, 3, 0, 2, 0, 4 };
	size_t row = (size_t)w * channels_of[colour_type] * depth / 8;
	bytes_t b = { 0 }, z = { 0 }, filtered = { 0 };
	put(&b, "\x89PNG\r\n\x1a\n", 8);
	unsigned char ihdr[13];
	uint32_t iw = claim_w ? claim_w : w, ih = claim_h ? claim_h : h;
	unsigned char dims[8] = { iw >> 24, iw >> 16, iw >> 8, iw, ih >> 24, ih >> 16, ih >> 8, ih };
	memcpy(ihdr, dims, 8);
	ihdr[8] = (unsigned char)depth;
	ihdr[9] = (unsigned char)colour_type;
	ihdr[10] = ihdr[11] = ihdr[12] = 0;
	put_chunk(&b, "IHDR", ihdr, 13);
	if (gamma_1e5) {
		unsigned char g[4] = { gamma_1e5 >> 24, gamma_1e5 >> 16, gamma_1e5 >> 8, gamma_1e5 };
		put_chunk(&b, "gAMA", g, 4);
	}
	for (uint32_t y = 0; y < h; y++) {
		put(&filtered, "\0", 1);
		put(&filtered, raw + y * row, row);
	}
	/* zlib stream of stored blocks */
	put(&z, "\x78\x01", 2);
	for (size_t off = 0; off < filtered.n || off == 0;) {
		size_t len = MIN(filtered.n - off, 65535);
		unsigned char hdr[5] = { off + len == filtered.n, len & 0xff, len >> 8, ~len & 0xff, (~len >> 8) & 0xff };
		put(&z, hdr, 5);
		put(&z, filtered.p + off, len);
		off += len;
		if (len == 0)
			break;
	}
	uint32_t a = 1, s = 0;
	for (size_t i = 0; i < filtered.n; i++) {
		a = (a + filtered.p[i]) % 65521;
		s = (s + a) % 65521;
	}
	put_be32(&z, (s << 16) | a);
	put_chunk(&b, "IDAT", z.p, z.n);
	put_chunk(&b, "IEND", NULL, 0);
	free(z.p);
	free(filtered.p);
	return b;
}

static const char *write_temp(const char *name, const void *data, size_t n)
{
	static char path[1024];
	snprintf(path, sizeof path, "%s/%s", harness_tmpdir(), name);
	FILE *f = fopen(path, "wb");
	if (!f)
		return NULL;
	if (n)
		fwrite(data, 1, n, f);
	fclose(f);
	return path;
}

/* Loads `b` from a path, a descriptor and memory; all three must agree. */
static int load_all_ways(const bytes_t *b, const image_limits_t *lim, raster_t *out, char *err, size_t errsz)
{
	const char *path = write_temp("img", b->p, b->n);
	raster_t via_fd, via_mem;
	image_source_t s_path = { .path = path, .fd = -1 };
	int r = image_load_luminance(&s_path, lim, out, NULL, err, errsz);
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	image_source_t s_fd = { .fd = fd, .name = "fd-image" };
	image_source_t s_mem = { .fd = -1, .data = b->p, .size = b->n, .name = "inline-image" };
	char e2[512], e3[512];
	int r_fd = image_load_luminance(&s_fd, lim, &via_fd, NULL, e2, sizeof e2);
	int r_mem = image_load_luminance(&s_mem, lim, &via_mem, NULL, e3, sizeof e3);
	close(fd);
	EXPECT_MSG((r < 0) == (r_fd < 0) && (r < 0) == (r_mem < 0),
		   "path gave %d, fd %d (%s), memory %d (%s)", r, r_fd, r_fd < 0 ? e2 : "", r_mem, r_mem < 0 ? e3 : "");
	if (r == 0 && r_fd == 0 && r_mem == 0) {
		EXPECT(via_fd.width == out->width && via_mem.height == out->height);
		for (size_t i = 0; i < out->width * out->height; i++)
			EXPECT(via_fd.v[i] == out->v[i] && via_mem.v[i] == out->v[i]);
	}
	raster_free(&via_fd);
	raster_free(&via_mem);
	return r;
}

/* ------------------------------------------------------------ tests */

TEST(srgb_transfer_function_matches_the_standard_and_round_trips)
{
	EXPECT_NEAR(srgb_to_linear(0.0), 0.0, 1e-15);
	EXPECT_NEAR(srgb_to_linear(1.0), 1.0, 1e-12);
	EXPECT_NEAR(srgb_to_linear(0.5), 0.214041140, 1e-8);
	EXPECT_NEAR(srgb_to_linear(0.04045), 0.04045 / 12.92, 1e-12); /* the two pieces meet */
	EXPECT_NEAR(linear_to_srgb(0.0031308), 0.0031308 * 12.92, 1e-7);
	for (int i = 0; i <= 1000; i++) {
		double v = i / 1000.0;
		EXPECT_NEAR(linear_to_srgb(srgb_to_linear(v)), v, 1e-12);
	}
}

TEST(eight_bit_grey_is_srgb_decoded)
{
	unsigned char raw[4 * 2] = { 0, 64, 128, 255, 10, 20, 30, 40 };
	bytes_t b = make_png(4, 2, 8, 0, raw, 0, 0, 0);
	raster_t r;
	char err[512];
	int rc = load_all_ways(&b, NULL, &r, err, sizeof err);
	EXPECT_MSG(rc == 0, "load failed: %s", err);
	if (rc == 0) {
		EXPECT_INT_EQ(r.width, 4);
		EXPECT_INT_EQ(r.height, 2);
		for (int i = 0; i < 8; i++)
			EXPECT_NEAR(r.v[i], srgb_to_linear(raw[i] / 255.0), 1e-6);
	}
	raster_free(&r);
	free(b.p);
}

TEST(sixteen_bit_png_marked_linear_is_not_decoded_again)
{
	unsigned char raw[2 * 2] = { 0x80, 0x00, 0x20, 0x00 }; /* 32768, 8192 */
	bytes_t b = make_png(2, 1, 16, 0, raw, 100000, 0, 0);
	raster_t r;
	image_info_t info;
	char err[512];
	image_source_t src = { .fd = -1, .data = b.p, .size = b.n };
	int rc = image_load_luminance(&src, NULL, &r, &info, err, sizeof err);
	EXPECT_MSG(rc == 0, "load failed: %s", err);
	if (rc == 0) {
		EXPECT_STR_EQ(info.encoding, "linear");
		EXPECT_NEAR(r.v[0], 32768 / 65535.0, 1e-6);
		EXPECT_NEAR(r.v[1], 8192 / 65535.0, 1e-6);
	}
	raster_free(&r);
	free(b.p);
}

TEST(colour_becomes_rec709_luminance_and_alpha_composites_on_white)
{
	unsigned char rgb[3 * 3] = { 255, 0, 0, 0, 255, 0, 0, 0, 255 };
	bytes_t b = make_png(3, 1, 8, 2, rgb, 0, 0, 0);
	raster_t r;
	char err[512];
	ASSERT_OK(load_all_ways(&b, NULL, &r, err, sizeof err));
	EXPECT_NEAR(r.v[0], 0.2126, 1e-6);
	EXPECT_NEAR(r.v[1], 0.7152, 1e-6);
	EXPECT_NEAR(r.v[2], 0.0722, 1e-6);
	raster_free(&r);
	free(b.p);

	unsigned char ga[2 * 3] = { 0, 0, 0, 255, 0, 128 }; /* transparent, opaque black, half */
	b = make_png(3, 1, 8, 4, ga, 0, 0, 0);
	ASSERT_OK(load_all_ways(&b, NULL, &r, err, sizeof err));
	EXPECT_NEAR(r.v[0], 1.0, 1e-6);
	EXPECT_NEAR(r.v[1], 0.0, 1e-6);
	EXPECT_NEAR(r.v[2], 1.0 - 128 / 255.0, 1e-6);
	raster_free(&r);
	free(b.p);
}

TEST(float_pfm_is_linear_and_16_bit_pgm_is_srgb)
{
	/* PFM: greyscale, little-endian (negative scale), rows bottom to top */
	bytes_t b = { 0 };
	const char *hdr = "Pf\n2 1\n-1.0\n";
	float v[2] = { 0.3f, 2.5f };
	put(&b, hdr, strlen(hdr));
	put(&b, v, sizeof v);
	raster_t r;
	char err[512];
	int rc = load_all_ways(&b, NULL, &r, err, sizeof err);
	EXPECT_MSG(rc == 0, "PFM: %s", err);
	if (rc == 0) {
		EXPECT_NEAR(r.v[0], 0.3, 1e-6);
		EXPECT_NEAR(r.v[1], 2.5, 1e-6); /* brighter than white is kept for the tone mapper */
	}
	raster_free(&r);
	free(b.p);

	b = (bytes_t){ 0 };
	const char *pgm = "P5\n1 1\n65535\n";
	put(&b, pgm, strlen(pgm));
	put(&b, "\x80\x00", 2);
	ASSERT_OK(load_all_ways(&b, NULL, &r, err, sizeof err));
	EXPECT_NEAR(r.v[0], srgb_to_linear(32768 / 65535.0), 1e-5);
	raster_free(&r);
	free(b.p);
}

TEST(float_pixels_that_are_no_light_are_refused_with_the_first_place)
{
	/* 3 x 2 PFM, rows bottom to top: bottom 0.1 0.2 NaN, top 0.4 -1 +inf */
	bytes_t b = { 0 };
	const char *hdr = "Pf\n3 2\n-1.0\n";
	float v[6] = { 0.1f, 0.2f, NAN, 0.4f, -1.0f, INFINITY };
	put(&b, hdr, strlen(hdr));
	put(&b, v, sizeof v);
	raster_t r = { 0 };
	char err[512] = "";
	EXPECT_INT_EQ(load_all_ways(&b, NULL, &r, err, sizeof err), -EINVAL);
	EXPECT_MSG(strstr(err, "3 pixel values are NaN, infinite or negative; the first is -1 at x 1, y 0"),
		   "error: %s", err);
	free(b.p);
	/* one is enough */
	b = (bytes_t){ 0 };
	float one[2] = { 0.5f, NAN };
	put(&b, "Pf\n2 1\n-1.0\n", strlen("Pf\n2 1\n-1.0\n"));
	put(&b, one, sizeof one);
	EXPECT_INT_EQ(load_all_ways(&b, NULL, &r, err, sizeof err), -EINVAL);
	EXPECT_MSG(strstr(err, "1 pixel value is NaN, infinite or negative; the first is nan at x 1, y 0"),
		   "error: %s", err);
	free(b.p);
}

TEST(box_reduction_while_reading_averages_linear_values)
{
	enum { W = 7, H = 5 };
	unsigned char raw[W * H];
	for (int i = 0; i < W * H; i++)
		raw[i] = (unsigned char)(i * 7);
	bytes_t b = make_png(W, H, 8, 0, raw, 0, 0, 0);
	image_limits_t lim = { .max_out_pixels = 12 }; /* 35 pixels -> factor 2 gives 4 x 3 = 12 */
	raster_t r;
	image_info_t info;
	char err[512];
	image_source_t src = { .fd = -1, .data = b.p, .size = b.n };
	ASSERT_OK(image_load_luminance(&src, &lim, &r, &info, err, sizeof err));
	EXPECT_INT_EQ(info.reduction, 2);
	EXPECT_INT_EQ(r.width, 4);
	EXPECT_INT_EQ(r.height, 3);
	/* the last column and row are partial blocks: averaged over what exists */
	for (int oy = 0; oy < 3; oy++)
		for (int ox = 0; ox < 4; ox++) {
			double sum = 0;
			int n = 0;
			for (int y = 2 * oy; y < MIN(2 * oy + 2, H); y++)
				for (int x = 2 * ox; x < MIN(2 * ox + 2, W); x++, n++)
					sum += srgb_to_linear(raw[y * W + x] / 255.0);
			EXPECT_NEAR(r.v[oy * 4 + ox], sum / n, 1e-6);
		}
	raster_free(&r);
	free(b.p);
}

TEST(png_writer_round_trips_through_the_reader)
{
	float v[6] = { 0, 0.01f, 0.2f, 0.5f, 0.9f, 1 };
	char path[1024], err[512];
	snprintf(path, sizeof path, "%s/w.png", harness_tmpdir());
	ASSERT_OK(image_write_png(path, v, 3, 2, 1, err, sizeof err));
	raster_t r;
	image_source_t src = { .path = path, .fd = -1 };
	ASSERT_OK(image_load_luminance(&src, NULL, &r, NULL, err, sizeof err));
	for (int i = 0; i < 6; i++) /* 8-bit sRGB steps: within half a code value */
		EXPECT_NEAR(linear_to_srgb(r.v[i]), linear_to_srgb(v[i]), 0.5 / 255 + 1e-6);
	raster_free(&r);
	EXPECT(image_write_png("/nonexistent-dir/x.png", v, 3, 2, 1, err, sizeof err) < 0);
	EXPECT(strstr(err, "/nonexistent-dir/x.png"));
}

TEST(jpeg_and_bmp_decode_and_their_truncations_are_refused)
{
	float v[32 * 24];
	for (int i = 0; i < 32 * 24; i++)
		v[i] = (float)((i % 32) / 31.0);
	const char *formats[] = { "jpg", "bmp" };
	for (size_t f = 0; f < ARRAY_SIZE(formats); f++) {
		char path[1024], err[512];
		snprintf(path, sizeof path, "%s/good.%s", harness_tmpdir(), formats[f]);
		ASSERT_OK(image_write_8bit(path, formats[f], v, 32, 24, 1, err, sizeof err));
		raster_t r;
		image_source_t src = { .path = path, .fd = -1 };
		int rc = image_load_luminance(&src, NULL, &r, NULL, err, sizeof err);
		EXPECT_MSG(rc == 0, "%s: %s", formats[f], err);
		if (rc < 0)
			continue;
		EXPECT_NEAR(r.v[5 * 32 + 16], v[5 * 32 + 16], 0.03); /* JPEG is lossy; BMP is exact */
		raster_free(&r);
		/* the same file cut in half, through all three sources */
		FILE *fp = fopen(path, "rb");
		ASSERT(fp);
		unsigned char buf[65536];
		size_t n = fread(buf, 1, sizeof buf, fp);
		fclose(fp);
		bytes_t half = { 0 };
		put(&half, buf, n / 2);
		rc = load_all_ways(&half, NULL, &r, err, sizeof err);
		EXPECT_MSG(rc < 0, "%s cut in half was accepted", formats[f]);
		if (rc == 0)
			raster_free(&r);
		free(half.p);
	}
}

static long max_rss_kb(void)
{
	struct rusage ru;
	getrusage(RUSAGE_SELF, &ru);
	return ru.ru_maxrss;
}

TEST(malformed_files_fail_clearly_without_large_allocations)
{
	const long rss_before_kb = max_rss_kb();
	unsigned char raw[64 * 64];
	for (size_t i = 0; i < sizeof raw; i++)
		raw[i] = (unsigned char)(i * 13);
	bytes_t good = make_png(64, 64, 8, 0, raw, 0, 0, 0);
	bytes_t huge = make_png(64, 64, 8, 0, raw, 0, 20000, 20000);   /* 400 Mpixel promised */
	bytes_t wide = make_png(64, 64, 8, 0, raw, 0, 0x7fffffff, 1);  /* beyond any sane width */
	bytes_t zero = make_png(64, 64, 8, 0, raw, 0, 0, 0);
	memset(zero.p + 16, 0, 4); /* IHDR width 0 (CRC now wrong too) */
	bytes_t truncated = { 0 };
	put(&truncated, good.p, good.n / 2);
	bytes_t corrupt = { 0 };
	put(&corrupt, good.p, good.n);
	for (size_t i = 200; i < 260; i++)
		corrupt.p[i] ^= 0x5a; /* inside IDAT: zlib and CRC both broken */
	bytes_t pgm_short = { 0 };
	put(&pgm_short, "P5\n1000 1000\n255\nabc", 20);
	bytes_t pgm_huge = { 0 };
	put(&pgm_huge, "P5\n100000 100000\n255\nabc", 24);
	bytes_t text = { 0 };
	put(&text, "hello, this is not an image\n", 28);
	bytes_t empty = { 0 };
	bytes_t tiff_junk = { 0 };
	put(&tiff_junk, "II*\0\xff\xff\xff\x7f junk", 13);

	const struct {
		const char *name;
		bytes_t *b;
		int code;
		const char *needle;
	} cases[] = {
		{ "huge header", &huge, -EFBIG, "limit" },
		{ "huge width", &wide, 0, "" },
		{ "zero width", &zero, 0, "" },
		{ "truncated", &truncated, 0, "truncated" },
		{ "corrupt", &corrupt, 0, "corrupt" },
		{ "truncated pgm", &pgm_short, 0, "truncated" },
		{ "huge pgm", &pgm_huge, -EFBIG, "limit" },
		{ "wrong magic", &text, 0, "" },
		{ "empty", &empty, 0, "empty" },
		{ "tiff junk", &tiff_junk, 0, "" },
	};
	for (size_t i = 0; i < ARRAY_SIZE(cases); i++) {
		raster_t r;
		char err[512] = "";
		int rc = load_all_ways(cases[i].b, NULL, &r, err, sizeof err);
		EXPECT_MSG(rc < 0, "%s: loaded as %zu x %zu", cases[i].name, r.width, r.height);
		if (cases[i].code)
			EXPECT_MSG(rc == cases[i].code, "%s: expected %d, got %d (%s)", cases[i].name, cases[i].code, rc, err);
		EXPECT_MSG(strstr(err, "img") && strlen(err) > 20 && strstr(err, cases[i].needle),
			   "%s: unhelpful message \"%s\"", cases[i].name, err);
		if (rc == 0)
			raster_free(&r);
		image_source_t mem = { .fd = -1, .data = cases[i].b->p, .size = cases[i].b->n, .name = "inline" };
		rc = image_load_luminance(&mem, NULL, &r, NULL, err, sizeof err);
		EXPECT_MSG(rc < 0 && strstr(err, "inline"), "%s from memory: %d \"%s\"", cases[i].name, rc, err);
		if (rc == 0)
			raster_free(&r);
	}
	/* the same image under a smaller cap is refused, above it accepted */
	raster_t r;
	char err[512];
	image_source_t mem = { .fd = -1, .data = good.p, .size = good.n };
	image_limits_t small = { .max_pixels = 64 * 64 - 1 }, exact = { .max_pixels = 64 * 64 };
	EXPECT_INT_EQ(image_load_luminance(&mem, &small, &r, NULL, err, sizeof err), -EFBIG);
	EXPECT(strstr(err, "4095"));
	EXPECT_OK(image_load_luminance(&mem, &exact, &r, NULL, err, sizeof err));
	raster_free(&r);
	/* a descriptor larger than its byte cap is not read at all */
	const char *path = write_temp("big", good.p, good.n);
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	image_limits_t bytes_cap = { .max_bytes = 100 };
	image_source_t s_fd = { .fd = fd, .name = "fd" };
	EXPECT_INT_EQ(image_load_luminance(&s_fd, &bytes_cap, &r, NULL, err, sizeof err), -EFBIG);
	close(fd);
	/* nothing above was allowed to allocate what the headers promised (a
	 * single 20000 x 20000 float buffer would be 1.6 GB); under ASan the
	 * shadow memory and the quarantine inflate the absolute figure, so only
	 * the growth is checked there */
	long growth_mb = (max_rss_kb() - rss_before_kb) / 1024;
	EXPECT_MSG(growth_mb < 64, "peak RSS grew by %ld MB while decoding malformed files", growth_mb);
#ifndef __SANITIZE_ADDRESS__
	EXPECT_MSG(max_rss_kb() / 1024 < 200, "peak RSS %ld MB", max_rss_kb() / 1024);
#endif
	bytes_t *all[] = { &good, &huge, &wide, &zero, &truncated, &corrupt, &pgm_short, &pgm_huge, &text, &tiff_junk };
	for (size_t i = 0; i < ARRAY_SIZE(all); i++)
		free(all[i]->p);
}
