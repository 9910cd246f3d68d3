/*
 * image_oiio.cpp — the OpenImageIO shim behind planner/image.h.
 *
 * This is the only file that includes OpenImageIO, and the only place an
 * image's bytes are interpreted. It is written for hostile input:
 *
 *  - the header is opened first and width x height x channels is compared
 *    with the caller's cap before any pixel buffer exists (OpenImageIO's
 *    "limits:imagesize_MB" does not cover PNG or JPEG in 2.4);
 *  - pixels are decoded a band of scanlines at a time into a buffer of at
 *    most ~4 MB, and reduced to one luminance float per (optionally box-
 *    reduced) pixel as they arrive, so memory is the output plus one band;
 *  - bytes from a descriptor, or a path that is not a regular file, are a
 *    stream: refused at once without an image signature, read into memory
 *    with a size cap set by the pixel limit, and decoded through an
 *    IOMemReader, so the daemon never opens a path and /dev/zero ends;
 *  - every OpenImageIO error string, and every C++ exception, is turned
 *    into a message and a negative errno at the extern "C" boundary.
 *
 * Linearisation. 8- and 16-bit files are sRGB-encoded unless their metadata
 * ("oiio:ColorSpace") says linear or names a gamma; float files are linear
 * unless they say sRGB. Colour becomes luminance with the Rec. 709 weights
 * on linear values. Alpha is composited onto white (the undrilled plate).
 */
#include "planner/image/image.h"

extern "C" {
#include "common/fileio.h"
}

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <new>
#include <string>
#include <vector>

using namespace OIIO;

namespace {

/* An error on its way to the boundary: a negative errno and a sentence. */
struct Failure {
	int code;
	std::string message;
};

[[noreturn]] void fail(int code, const std::string &message) { throw Failure{ code, message }; }

std::string one_line(std::string s)
{
	std::replace(s.begin(), s.end(), '\n', ' ');
	while (!s.empty() && s.back() == ' ')
		s.pop_back();
	return s.empty() ? std::string("no reason given by the decoder") : s;
}

void put_err(char *err, size_t errsz, const std::string &msg)
{
	if (err && errsz)
		snprintf(err, errsz, "%s", msg.c_str());
}

/* Decoder threads would only compete with the planner for two cores, and a
 * planner child under resource limits should not spawn a pool. */
void configure_once()
{
	static std::once_flag once;
	std::call_once(once, [] {
		OIIO::attribute("threads", 1);
		OIIO::attribute("exr_threads", 1);
	});
}

/* Inline bytes have no file name to guess a format from, so the signature
 * picks the reader. Anything else is refused as not an image. */
const char *format_from_signature(const unsigned char *p, size_t n)
{
	struct sig {
		const char *ext;
		size_t offset;
		const char *bytes;
		size_t len;
	};
	static const sig sigs[] = {
		{ "png", 0, "\x89PNG\r\n\x1a\n", 8 }, { "jpg", 0, "\xff\xd8\xff", 3 },
		{ "tif", 0, "II*\0", 4 },            { "tif", 0, "MM\0*", 4 },
		{ "exr", 0, "\x76\x2f\x31\x01", 4 }, { "bmp", 0, "BM", 2 },
		{ "gif", 0, "GIF8", 4 },             { "hdr", 0, "#?RADIANCE", 10 },
		{ "hdr", 0, "#?RGBE", 6 },           { "webp", 8, "WEBP", 4 },
		{ "psd", 0, "8BPS", 4 },             { "dpx", 0, "SDPX", 4 },
		{ "dpx", 0, "XPDS", 4 },             { "jp2", 4, "jP  ", 4 },
		{ "fits", 0, "SIMPLE", 6 },
	};
	for (const sig &s : sigs)
		if (n >= s.offset + s.len && !memcmp(p + s.offset, s.bytes, s.len))
			return s.ext;
	if (n >= 2 && p[0] == 'P' && ((p[1] >= '1' && p[1] <= '6') || p[1] == 'f' || p[1] == 'F'))
		return "pnm";
	return nullptr;
}

const char unknown_format[] = ": not an image in a format pitmill recognises (unknown signature; use PNG, JPEG, "
			      "TIFF, OpenEXR, BMP, GIF, HDR, PNM/PFM, WebP, PSD, DPX, JPEG 2000 or FITS)";

uint32_t be32(const unsigned char *p)
{
	return ((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) | ((uint32_t)p[2] << 8) | p[3];
}

/* CRC-32 as PNG chunks carry it (ISO 3309, the polynomial reflected). */
uint32_t crc32_update(uint32_t crc, const unsigned char *p, size_t n)
{
	static uint32_t table[256];
	static std::once_flag once;
	std::call_once(once, [] {
		for (uint32_t i = 0; i < 256; i++) {
			uint32_t c = i;
			for (int k = 0; k < 8; k++)
				c = c & 1 ? 0xedb88320u ^ (c >> 1) : c >> 1;
			table[i] = c;
		}
	});
	for (size_t i = 0; i < n; i++)
		crc = table[(crc ^ p[i]) & 0xff] ^ (crc >> 8);
	return crc;
}

/* A PNG is a signature and a chain of chunks ending in IEND, each with a
 * CRC. Walking the chain finds a cut-off or damaged file before libpng
 * does: libpng reports truncation by longjmp through OpenImageIO's reader,
 * which leaks and leaves a half-read image behind, and prints a bad CRC
 * raw onto stderr ("libpng error: IHDR: CRC error") before its caller can
 * say anything. `read_at(off, buf, n)` returns false past the end; `size`
 * is the file's length. Returns what is wrong, or "". */
template <typename ReadAt> std::string png_chunk_problem(ReadAt read_at, uint64_t size)
{
	const std::string truncated = "truncated PNG (its chunks end before IEND)";
	uint64_t off = 8;
	unsigned char h[8], c[4];
	std::vector<unsigned char> piece(1u << 16);
	while (off + 12 <= size && read_at(off, h, 8)) {
		uint64_t len = be32(h);
		if (off + 12 + len > size)
			return truncated;
		uint32_t crc = crc32_update(0xffffffffu, h + 4, 4);
		for (uint64_t done = 0; done < len;) {
			size_t k = (size_t)std::min<uint64_t>(piece.size(), len - done);
			if (!read_at(off + 8 + done, piece.data(), k))
				return truncated;
			crc = crc32_update(crc, piece.data(), k);
			done += k;
		}
		if (!read_at(off + 8 + len, c, 4))
			return truncated;
		if ((crc ^ 0xffffffffu) != be32(c)) {
			std::string type;
			for (int i = 4; i < 8; i++)
				type += isalpha(h[i]) ? (char)h[i] : '?';
			return "corrupt PNG: its " + type + " chunk at byte " + std::to_string(off) +
			       " fails its CRC check (the file is damaged; copy it again from its source)";
		}
		if (!memcmp(h + 4, "IEND", 4))
			return "";
		off += 12 + len;
	}
	return truncated;
}

void check_png_structure(const std::string &name, const unsigned char *data, size_t size)
{
	auto at = [&](uint64_t off, unsigned char *buf, size_t n) {
		if (off + n > size)
			return false;
		memcpy(buf, data + off, n);
		return true;
	};
	std::string problem = png_chunk_problem(at, size);
	if (!problem.empty())
		fail(-EINVAL, name + ": " + problem);
}

void check_png_file(const std::string &name, const char *path, uint64_t size)
{
	std::unique_ptr<FILE, int (*)(FILE *)> f(fopen(path, "rbe"), fclose);
	unsigned char sig[8];
	if (!f || fread(sig, 1, 8, f.get()) != 8 || memcmp(sig, "\x89PNG\r\n\x1a\n", 8))
		return; /* not a PNG: OpenImageIO decides */
	auto at = [&](uint64_t off, unsigned char *buf, size_t n) {
		return fseeko(f.get(), (off_t)off, SEEK_SET) == 0 && fread(buf, 1, n, f.get()) == n;
	};
	std::string problem = png_chunk_problem(at, size);
	if (!problem.empty())
		fail(-EINVAL, name + ": " + problem);
}

/* The pixel limit bounds a stream's bytes too: 8 a value (FITS doubles,
 * the widest sample stored) and 1 MiB of headers and metadata. */
uint64_t stream_cap(const image_limits_t *limits, uint64_t max_pixels)
{
	uint64_t cap = limits && limits->max_bytes ? limits->max_bytes : IMAGE_DEFAULT_MAX_BYTES;
	uint64_t by_pixels = max_pixels > (UINT64_MAX >> 4) ? UINT64_MAX : 8 * max_pixels + (1u << 20);
	return std::min(cap, by_pixels);
}

std::string raise_hint(const image_limits_t *limits)
{
	return limits && limits->raise_hint ? std::string(limits->raise_hint) + " raises it if the image is genuine"
					    : std::string("raise the limit if the image is genuine");
}

uint64_t pixel_cap(const image_limits_t *limits)
{
	return limits && limits->max_pixels ? limits->max_pixels : IMAGE_DEFAULT_MAX_PIXELS;
}

enum class Encoding { srgb, linear, gamma };

struct Decoder {
	std::string name;
	std::vector<unsigned char> bytes;       /* a stream's contents, read into memory */
	std::unique_ptr<Filesystem::IOMemReader> proxy;
	ImageInput::unique_ptr in;

	/* A stream is not probed by every decoder in turn (which reads /dev/zero
	 * for ever): its first bytes must be a known signature, and it is read
	 * only up to the cap, refused the moment it passes it. */
	void read_stream(int fd, const image_limits_t *limits)
	{
		unsigned char head[16];
		size_t got = 0;
		while (got < sizeof head) {
			ssize_t k = read(fd, head + got, sizeof head - got);
			if (k < 0 && errno == EINTR)
				continue;
			if (k < 0)
				fail(-errno, name + ": cannot read: " + strerror(errno));
			if (k == 0)
				break;
			got += (size_t)k;
		}
		if (got == 0)
			fail(-EINVAL, name + ": empty (0 bytes): not an image");
		if (!format_from_signature(head, got))
			fail(-EINVAL, name + unknown_format);
		const uint64_t cap = stream_cap(limits, pixel_cap(limits));
		char *rest = nullptr;
		size_t len = 0;
		int r = got < sizeof head ? 0 : read_fd_full(fd, (size_t)(cap - got), &rest, &len);
		if (r == -EFBIG)
			fail(r, name + ": more than the " + std::to_string(cap) + "-byte limit for an image read from a "
					      "stream (8 bytes for each of the " + std::to_string(pixel_cap(limits)) +
					      " values the pixel limit allows; " + raise_hint(limits) + ")");
		if (r < 0)
			fail(r, name + ": cannot read: " + strerror(-r));
		bytes.assign(head, head + got);
		bytes.insert(bytes.end(), rest, rest + len);
		free(rest);
	}

	void open_path(const char *path, const image_limits_t *limits, ImageSpec &config)
	{
		struct stat st;
		if (stat(path, &st) < 0)
			fail(-errno, name + (errno == ENOENT ? std::string(": no such file")
							   : ": cannot read: " + std::string(strerror(errno))));
		if (S_ISDIR(st.st_mode))
			fail(-EISDIR, name + ": is a directory, not an image; name an image file");
		if (!S_ISREG(st.st_mode)) {
			std::unique_ptr<int, void (*)(int *)> fd(new int(::open(path, O_RDONLY | O_CLOEXEC)), [](int *p) {
				if (*p >= 0)
					close(*p);
				delete p;
			});
			if (*fd < 0)
				fail(-errno, name + ": cannot open: " + strerror(errno));
			read_stream(*fd, limits);
			return;
		}
		if (st.st_size == 0)
			fail(-EINVAL, name + ": empty (0 bytes): not an image");
		check_png_file(name, path, (uint64_t)st.st_size);
		in = ImageInput::open(path, &config);
		if (!in)
			fail(-EINVAL, name + ": cannot read as an image: " + one_line(OIIO::geterror()));
	}

	void open(const image_source_t *src, const image_limits_t *limits)
	{
		ImageSpec config;
		config.attribute("oiio:UnassociatedAlpha", 1);
		const unsigned char *data = static_cast<const unsigned char *>(src->data);
		size_t size = src->size;
		if (src->path) {
			open_path(src->path, limits, config);
			if (in)
				return;
		} else if (src->fd >= 0) {
			read_stream(src->fd, limits);
		}
		if (src->path || src->fd >= 0) {
			data = bytes.data();
			size = bytes.size();
		}
		if (!data || size == 0)
			fail(-EINVAL, name + ": empty (0 bytes): not an image");
		const char *ext = format_from_signature(data, size);
		if (!ext)
			fail(-EINVAL, name + unknown_format);
		if (!strcmp(ext, "png"))
			check_png_structure(name, data, size);
		proxy.reset(new Filesystem::IOMemReader(data, size));
		Filesystem::IOProxy *p = proxy.get();
		config.attribute("oiio:ioproxy", TypeDesc::PTR, &p);
		in = ImageInput::create(ext, false, &config, p);
		if (!in)
			fail(-EINVAL, name + ": no decoder for " + ext + " data: " + one_line(OIIO::geterror()));
		if (!in->supports("ioproxy"))
			fail(-EINVAL, name + ": " + ext + " images cannot be decoded from memory by this build");
		ImageSpec spec;
		if (!in->open(std::string("memory.") + ext, spec, config))
			fail(-EINVAL, name + ": cannot read as an image: " + one_line(in->geterror()));
	}
};

Encoding encoding_of(const ImageSpec &spec, float *gamma)
{
	std::string cs = spec.get_string_attribute("oiio:ColorSpace");
	std::string lower = cs;
	std::transform(lower.begin(), lower.end(), lower.begin(), ::tolower);
	*gamma = spec.get_float_attribute("oiio:Gamma", 0.0f);
	if (lower.find("linear") != std::string::npos)
		return Encoding::linear;
	if (lower.rfind("gamma", 0) == 0 && *gamma > 0.0f)
		return std::fabs(*gamma - 1.0f) < 1e-3f ? Encoding::linear : Encoding::gamma;
	if (lower == "srgb")
		return Encoding::srgb;
	return spec.format.is_floating_point() ? Encoding::linear : Encoding::srgb;
}

/* The box-reduction factor so that the output has at most `cap` pixels. */
unsigned reduction_for(uint64_t w, uint64_t h, uint64_t cap)
{
	if (!cap || w * h <= cap)
		return 1;
	unsigned k = (unsigned)std::ceil(std::sqrt((double)(w * h) / (double)cap));
	while (((w + k - 1) / k) * ((h + k - 1) / k) > cap)
		k++;
	return k;
}

void decode(const image_source_t *src, const image_limits_t *limits, raster_t *out, raster_t *clipped,
	    image_info_t *info)
{
	Decoder d;
	d.name = src->name ? src->name : src->path ? src->path : "image";
	d.open(src, limits);
	const ImageSpec &spec = d.in->spec();

	/* The size check: before anything proportional to the image exists. */
	uint64_t cap = pixel_cap(limits);
	if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0 || spec.depth <= 0)
		fail(-EINVAL, d.name + ": the header gives an empty or negative size (" + std::to_string(spec.width) +
				      " x " + std::to_string(spec.height) + " x " + std::to_string(spec.nchannels) + ")");
	uint64_t w = (uint64_t)spec.width, h = (uint64_t)spec.height, nch = (uint64_t)spec.nchannels;
	if (w > cap || h > cap || nch > cap || w * h > cap / nch || (uint64_t)spec.depth > cap / (w * h * nch))
		fail(-EFBIG, d.name + ": " + std::to_string(w) + " x " + std::to_string(h) + " pixels x " +
				     std::to_string(nch) + (nch == 1 ? " channel" : " channels") + " is more than the limit of " + std::to_string(cap) +
				     " values (" + raise_hint(limits) + ")");

	float gamma = 0;
	Encoding enc = encoding_of(spec, &gamma);
	const int alpha = spec.alpha_channel >= 0 && spec.alpha_channel < spec.nchannels ? spec.alpha_channel : -1;
	const bool associated = alpha >= 0 && spec.get_int_attribute("oiio:UnassociatedAlpha", 0) == 0;
	int colour[3] = { -1, -1, -1 }, n_colour = 0;
	for (int c = 0; c < spec.nchannels && n_colour < 3; c++)
		if (c != alpha)
			colour[n_colour++] = c;
	if (n_colour == 0)
		fail(-EINVAL, d.name + ": has only an alpha channel, no image to reproduce");
	const bool rgb = n_colour == 3;

	auto linearise = [&](float v) -> double {
		double x = std::isfinite(v) ? std::max(0.0f, v) : 0.0;
		switch (enc) {
		case Encoding::srgb: return srgb_to_linear(std::min(x, 1.0));
		case Encoding::gamma: return std::pow(x, (double)gamma);
		case Encoding::linear: break;
		}
		return x;
	};

	const unsigned k = reduction_for(w, h, limits ? limits->max_out_pixels : 0);
	const size_t ow = (size_t)((w + k - 1) / k), oh = (size_t)((h + k - 1) / k);
	if (raster_alloc(out, ow, oh) < 0 || (clipped && raster_alloc(clipped, ow, oh) < 0))
		throw std::bad_alloc();
	std::vector<double> acc(ow, 0.0), acc_clipped(ow, 0.0);
	/* an integer format's top code reads as 1.0; half a code below is still it */
	const float top_code = spec.format.is_floating_point() ? INFINITY : 1.0f - 0.5f / 255.0f;
	/* NaN, infinite or negative values (float formats can hold them) are no
	 * light the plate can show: refused, counted over the whole image, with
	 * the first one's place, rather than quietly made black. */
	uint64_t n_bad = 0;
	size_t bad_x = 0, bad_y = 0;
	float bad_v = 0;
	auto check_value = [&](float v, size_t x, size_t y) {
		if (v >= 0 && std::isfinite(v))
			return;
		if (!n_bad++)
			bad_x = x, bad_y = y, bad_v = v;
	};
	const size_t band = (size_t)std::max<uint64_t>(1, std::min<uint64_t>(h, (1u << 20) / (w * nch) + 1));
	std::vector<float> buf(band * (size_t)(w * nch));

	for (size_t y0 = 0; y0 < h; y0 += band) {
		size_t y1 = std::min<size_t>(h, y0 + band);
		if (!d.in->read_scanlines(0, 0, (int)y0, (int)y1, 0, 0, spec.nchannels, TypeFloat, buf.data()))
			fail(-EINVAL, d.name + ": corrupt or truncated image data near row " + std::to_string(y0) + ": " +
					      one_line(d.in->geterror()));
		if (limits && limits->progress)
			limits->progress(limits->progress_userdata, y1, h);
		for (size_t y = y0; y < y1; y++) {
			const float *row = &buf[(y - y0) * (size_t)(w * nch)];
			for (size_t x = 0; x < w; x++) {
				const float *px = row + x * nch;
				for (int c = 0; c < n_colour; c++)
					check_value(px[colour[c]], x, y);
				if (alpha >= 0)
					check_value(px[alpha], x, y);
				double a = alpha >= 0 && std::isfinite(px[alpha]) ? std::clamp(px[alpha], 0.0f, 1.0f) : 1.0;
				double unpremul = associated && a > 0 ? 1.0 / a : 1.0;
				double lum;
				if (rgb)
					lum = 0.2126 * linearise((float)(px[colour[0]] * unpremul)) +
					      0.7152 * linearise((float)(px[colour[1]] * unpremul)) +
					      0.0722 * linearise((float)(px[colour[2]] * unpremul));
				else
					lum = linearise((float)(px[colour[0]] * unpremul));
				acc[x / k] += a * lum + (1.0 - a);
				bool at_top = false;
				for (int c = 0; c < n_colour; c++)
					at_top |= px[colour[c]] >= top_code;
				acc_clipped[x / k] += at_top;
			}
			bool last_of_block = (y + 1) % k == 0 || y + 1 == h;
			if (!last_of_block)
				continue;
			size_t oy = y / k, rows = y - oy * k + 1;
			for (size_t ox = 0; ox < ow; ox++) {
				size_t cols = std::min<size_t>(k, (size_t)w - ox * k);
				out->v[oy * ow + ox] = (float)(acc[ox] / (double)(cols * rows));
				if (clipped)
					clipped->v[oy * ow + ox] = (float)(acc_clipped[ox] / (double)(cols * rows));
				acc[ox] = acc_clipped[ox] = 0;
			}
		}
	}
	/* Some decoders (libjpeg on a cut-off stream) carry on and only record a
	 * complaint; a reproduction of half an image is not what was asked for. */
	if (d.in->has_error())
		fail(-EINVAL, d.name + ": corrupt or truncated image data: " + one_line(d.in->geterror()));
	if (n_bad) {
		char what[160];
		snprintf(what, sizeof what, "%" PRIu64 " pixel value%s NaN, infinite or negative; the first is %g at x %zu, "
			 "y %zu (from the top left)", n_bad, n_bad == 1 ? " is" : "s are", (double)bad_v, bad_x, bad_y);
		fail(-EINVAL, d.name + ": " + what + ": a picture needs finite values >= 0 (fix or clamp it first)");
	}

	if (info) {
		memset(info, 0, sizeof *info);
		info->width = (size_t)w;
		info->height = (size_t)h;
		info->channels = (size_t)nch;
		snprintf(info->format, sizeof info->format, "%s", d.in->format_name());
		if (enc == Encoding::gamma)
			snprintf(info->encoding, sizeof info->encoding, "gamma %.3g", gamma);
		else
			snprintf(info->encoding, sizeof info->encoding, "%s", enc == Encoding::srgb ? "sRGB" : "linear");
		info->reduction = k;
		info->alpha = alpha >= 0;
	}
}

} // namespace

extern "C" double srgb_to_linear(double v)
{
	return v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4);
}

extern "C" double linear_to_srgb(double v)
{
	return v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
}

extern "C" int image_load_luminance(const image_source_t *src, const image_limits_t *limits, raster_t *out,
				    image_info_t *info, char *err, size_t errsz)
{
	return image_load_luminance_clipped(src, limits, out, NULL, info, err, errsz);
}

extern "C" int image_load_luminance_clipped(const image_source_t *src, const image_limits_t *limits, raster_t *out,
					    raster_t *clipped, image_info_t *info, char *err, size_t errsz)
{
	memset(out, 0, sizeof *out);
	if (clipped)
		memset(clipped, 0, sizeof *clipped);
	/* on any failure neither raster is left allocated */
	auto release = [&] {
		raster_free(out);
		if (clipped)
			raster_free(clipped);
	};
	try {
		configure_once();
		decode(src, limits, out, clipped, info);
		return 0;
	} catch (const Failure &f) {
		put_err(err, errsz, f.message);
		release();
		return f.code;
	} catch (const std::bad_alloc &) {
		put_err(err, errsz, std::string(src->name ? src->name : "image") + ": out of memory while decoding");
		release();
		return -ENOMEM;
	} catch (const std::exception &e) {
		put_err(err, errsz, std::string(src->name ? src->name : "image") + ": decoder failed: " + e.what());
		release();
		return -EINVAL;
	} catch (...) {
		put_err(err, errsz, std::string(src->name ? src->name : "image") + ": decoder failed");
		release();
		return -EINVAL;
	}
}

extern "C" int image_write_8bit(const char *path, const char *format, const float *linear, size_t width,
				size_t height, size_t channels, char *err, size_t errsz)
{
	try {
		configure_once();
		if (strcmp(format, "png") && strcmp(format, "jpg") && strcmp(format, "bmp"))
			fail(-EINVAL, std::string(path) + ": cannot write " + format + " images (png, jpg or bmp)");
		if (width == 0 || height == 0 || (channels != 1 && channels != 3) || width > INT32_MAX ||
		    height > INT32_MAX)
			fail(-EINVAL, std::string(path) + ": cannot write a " + std::to_string(width) + " x " +
					      std::to_string(height) + " x " + std::to_string(channels) + " PNG");
		std::vector<unsigned char> px(width * height * channels);
		for (size_t i = 0; i < px.size(); i++) {
			double v = std::isfinite(linear[i]) ? std::clamp((double)linear[i], 0.0, 1.0) : 0.0;
			px[i] = (unsigned char)std::lround(255.0 * linear_to_srgb(v));
		}
		std::vector<unsigned char> encoded;
		Filesystem::IOVecOutput sink(encoded);
		ImageSpec spec((int)width, (int)height, (int)channels, TypeUInt8);
		spec.attribute("oiio:ColorSpace", "sRGB");
		auto out = ImageOutput::create(format, &sink);
		if (!out || !out->open(std::string(path), spec) || !out->write_image(TypeUInt8, px.data()) ||
		    !out->close())
			fail(-EIO, std::string(path) + ": cannot encode " + format + ": " +
					   one_line(out ? out->geterror() : OIIO::geterror()));
		int r = write_output_file(path, encoded.data(), encoded.size(), 0644);
		if (r < 0)
			fail(r, std::string(path) + ": cannot write: " + strerror(-r));
		return 0;
	} catch (const Failure &f) {
		put_err(err, errsz, f.message);
		return f.code;
	} catch (const std::exception &e) {
		put_err(err, errsz, std::string(path) + ": cannot write image: " + e.what());
		return -EIO;
	} catch (...) {
		put_err(err, errsz, std::string(path) + ": cannot write image");
		return -EIO;
	}
}
