/* SPDX-License-Identifier: BSD-3-Clause */
#include "ls_frame.h"

#include <errno.h>
#include <string.h>

#include "ls_crc.h"

static uint16_t get_le16(const uint8_t *p)
{
	return (uint16_t)(p[0] | (p[1] << 8));
}

static uint32_t get_le32(const uint8_t *p)
{
	return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
	       ((uint32_t)p[3] << 24);
}

static void put_le16(uint8_t *p, uint16_t v)
{
	p[0] = (uint8_t)v;
	p[1] = (uint8_t)(v >> 8);
}

static void put_le32(uint8_t *p, uint32_t v)
{
	p[0] = (uint8_t)v;
	p[1] = (uint8_t)(v >> 8);
	p[2] = (uint8_t)(v >> 16);
	p[3] = (uint8_t)(v >> 24);
}

void ls_frame_decoder_init(struct ls_frame_decoder *d)
{
	memset(d, 0, sizeof(*d));
}

/* Discard the first n held bytes. */
static void drop_front(struct ls_frame_decoder *d, size_t n)
{
	if (n >= d->len) {
		d->start = 0;
		d->len = 0;
		return;
	}
	d->start += n;
	d->len -= n;
}

/* Take up to @p n input bytes (never holding more than one maximal frame); returns how many. */
static size_t take_input(struct ls_frame_decoder *d, const uint8_t *in, size_t n)
{
	size_t room = LS_FRAME_MAX_LEN - d->len;
	size_t take = n < room ? n : room;

	if (take == 0) {
		return 0;
	}
	if (d->start + d->len + take > sizeof(d->buf)) {
		memmove(d->buf, d->buf + d->start, d->len);
		d->start = 0;
	}
	memcpy(d->buf + d->start + d->len, in, take);
	d->len += take;
	return take;
}

/* Reject the candidate at offset 0: discard one byte so the scan resumes right after its magic. */
static int reject(struct ls_frame_decoder *d, uint64_t *counter, int event)
{
	(*counter)++;
	d->stats.bytes_skipped++;
	drop_front(d, 1);
	return event;
}

/* Discard bytes before the first possible magic. A lone trailing 'L' is kept. */
static void skip_to_magic(struct ls_frame_decoder *d)
{
	const uint8_t *b = d->buf + d->start;
	size_t i = 0;

	while (i < d->len) {
		if (b[i] == LS_FRAME_MAGIC0 && (i + 1 == d->len || b[i + 1] == LS_FRAME_MAGIC1)) {
			break;
		}
		i++;
	}
	if (i > 0) {
		d->stats.bytes_skipped += i;
		drop_front(d, i);
	}
}

/* Does a complete frame with good CRCs start at offset @p at? */
static int complete_frame_at(const struct ls_frame_decoder *d, size_t at)
{
	const uint8_t *h = d->buf + d->start + at;
	size_t avail = d->len - at;

	if (avail < LS_FRAME_OVERHEAD || h[0] != LS_FRAME_MAGIC0 || h[1] != LS_FRAME_MAGIC1 ||
	    h[2] != LS_FRAME_VERSION || get_le16(h + 6) != ls_crc16(h, 6)) {
		return 0;
	}
	size_t plen = get_le16(h + 4);

	return plen <= LS_FRAME_MAX_PAYLOAD && plen + LS_FRAME_OVERHEAD <= avail &&
	       get_le32(h + LS_FRAME_HEADER_LEN + plen) == ls_crc32c(h + LS_FRAME_HEADER_LEN, plen);
}

/* Offset of the first complete good frame at or after @p from, or 0 when there is none. */
static size_t find_complete_frame(const struct ls_frame_decoder *d, size_t from)
{
	for (size_t k = from; k + LS_FRAME_OVERHEAD <= d->len; k++) {
		if (complete_frame_at(d, k)) {
			return k;
		}
	}
	return 0;
}

int ls_frame_decoder_feed(struct ls_frame_decoder *d, const uint8_t *in, size_t in_len,
			  size_t *consumed, struct ls_frame *out)
{
	*consumed = 0;
	if (d->drop > 0) {
		drop_front(d, d->drop);
		d->drop = 0;
	}
	for (;;) {
		/* Take as much input as fits: at most one maximal frame is held. */
		*consumed += take_input(d, in + *consumed, in_len - *consumed);

		skip_to_magic(d);
		if (d->len < LS_FRAME_HEADER_LEN) {
			if (*consumed == in_len) {
				return LS_FRAME_NEED_MORE;
			}
			continue;
		}

		const uint8_t *h = d->buf + d->start;

		if (get_le16(h + 6) != ls_crc16(h, 6)) {
			return reject(d, &d->stats.bad_header, LS_FRAME_BAD_HEADER);
		}
		if (h[2] != LS_FRAME_VERSION) {
			d->last_version = h[2];
			return reject(d, &d->stats.bad_version, LS_FRAME_BAD_VERSION);
		}
		size_t plen = get_le16(h + 4);

		if (plen > LS_FRAME_MAX_PAYLOAD) {
			return reject(d, &d->stats.oversize, LS_FRAME_OVERSIZE);
		}
		size_t flen = plen + LS_FRAME_OVERHEAD;

		if (d->len < flen) {
			/* flen <= LS_FRAME_MAX_LEN: either more input fits or the input is exhausted. */
			if (*consumed < in_len) {
				continue;
			}
			/* A truncated frame must not hold back a complete one sent after it. */
			size_t k = find_complete_frame(d, 1);

			if (k == 0) {
				return LS_FRAME_NEED_MORE;
			}
			d->stats.truncated++;
			d->stats.bytes_skipped += k;
			drop_front(d, k);
			return LS_FRAME_TRUNCATED;
		}
		if (get_le32(h + LS_FRAME_HEADER_LEN + plen) !=
		    ls_crc32c(h + LS_FRAME_HEADER_LEN, plen)) {
			return reject(d, &d->stats.bad_payload, LS_FRAME_BAD_PAYLOAD);
		}
		out->payload = h + LS_FRAME_HEADER_LEN;
		out->len = plen;
		out->version = h[2];
		out->flags = h[3];
		d->drop = flen;
		d->stats.frames_ok++;
		return LS_FRAME_OK;
	}
}

int ls_frame_write_header(uint8_t version, size_t len, uint8_t *out, size_t cap)
{
	if (len > LS_FRAME_MAX_PAYLOAD) {
		return -EMSGSIZE;
	}
	if (cap < LS_FRAME_HEADER_LEN) {
		return -ENOSPC;
	}
	out[0] = LS_FRAME_MAGIC0;
	out[1] = LS_FRAME_MAGIC1;
	out[2] = version;
	out[3] = 0;
	put_le16(out + 4, (uint16_t)len);
	put_le16(out + 6, ls_crc16(out, 6));
	return (int)LS_FRAME_HEADER_LEN;
}

int ls_frame_encode(const uint8_t *payload, size_t len, uint8_t *out, size_t cap)
{
	if (len > LS_FRAME_MAX_PAYLOAD) {
		return -EMSGSIZE;
	}
	if (cap < len + LS_FRAME_OVERHEAD) {
		return -ENOSPC;
	}
	int rc = ls_frame_write_header(LS_FRAME_VERSION, len, out, cap);

	if (rc < 0) {
		return rc;
	}
	if (len > 0) {
		memmove(out + LS_FRAME_HEADER_LEN, payload, len);
	}
	put_le32(out + LS_FRAME_HEADER_LEN + len, ls_crc32c(out + LS_FRAME_HEADER_LEN, len));
	return (int)(len + LS_FRAME_OVERHEAD);
}

const char *ls_frame_event_name(int event)
{
	switch (event) {
	case LS_FRAME_NEED_MORE:
		return "need-more";
	case LS_FRAME_OK:
		return "ok";
	case LS_FRAME_BAD_HEADER:
		return "bad-header-crc";
	case LS_FRAME_BAD_VERSION:
		return "bad-version";
	case LS_FRAME_OVERSIZE:
		return "oversize";
	case LS_FRAME_BAD_PAYLOAD:
		return "bad-payload-crc";
	case LS_FRAME_TRUNCATED:
		return "truncated";
	default:
		return "unknown";
	}
}
