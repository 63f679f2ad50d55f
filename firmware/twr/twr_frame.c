/* SPDX-License-Identifier: BSD-3-Clause */
#include <errno.h>
#include <string.h>

#include "twr_frame.h"
#include "twr_time.h"

#define PAYLOAD_HDR 3u /* function code + exchange id */

size_t twr_frame_len(uint8_t type)
{
	switch (type) {
	case TWR_MSG_POLL:
	case TWR_MSG_FINAL:
		return TWR_FRAME_MHR_LEN + PAYLOAD_HDR;
	case TWR_MSG_RESPONSE:
		return TWR_FRAME_MHR_LEN + PAYLOAD_HDR + 5u;
	case TWR_MSG_REPORT:
		return TWR_FRAME_MHR_LEN + PAYLOAD_HDR + 15u;
	default:
		return 0;
	}
}

static unsigned n_ts(uint8_t type)
{
	return type == TWR_MSG_RESPONSE ? 1u : (type == TWR_MSG_REPORT ? 3u : 0u);
}

static void put16(uint8_t *p, uint16_t v)
{
	p[0] = (uint8_t)v;
	p[1] = (uint8_t)(v >> 8);
}

static uint16_t get16(const uint8_t *p)
{
	return (uint16_t)(p[0] | (p[1] << 8));
}

int twr_frame_encode(const struct twr_frame *f, uint8_t *out, size_t cap, size_t *len)
{
	const size_t n = twr_frame_len(f->type);

	if (n == 0) {
		return -EINVAL;
	}
	if (cap < n) {
		return -ENOSPC;
	}
	put16(out, TWR_FRAME_FC);
	out[2] = f->seq;
	put16(out + 3, f->pan_id);
	put16(out + 5, f->dst);
	put16(out + 7, f->src);
	out[9] = f->type;
	put16(out + 10, f->xid);
	for (unsigned i = 0; i < n_ts(f->type); i++) {
		uint64_t t = f->ts[i] & TWR_TS_MASK;

		for (unsigned b = 0; b < 5; b++) {
			out[12 + 5 * i + b] = (uint8_t)(t >> (8 * b));
		}
	}
	*len = n;
	return 0;
}

int twr_frame_decode(const uint8_t *in, size_t len, struct twr_frame *f)
{
	memset(f, 0, sizeof(*f));
	if (len < TWR_FRAME_MHR_LEN + PAYLOAD_HDR || get16(in) != TWR_FRAME_FC) {
		return -EBADMSG;
	}
	f->seq = in[2];
	f->pan_id = get16(in + 3);
	f->dst = get16(in + 5);
	f->src = get16(in + 7);
	f->type = in[9];
	f->xid = get16(in + 10);
	const size_t n = twr_frame_len(f->type);

	if (n == 0) {
		return -ENOMSG;
	}
	if (len != n) {
		return -EBADMSG;
	}
	for (unsigned i = 0; i < n_ts(f->type); i++) {
		uint64_t t = 0;

		for (unsigned b = 5; b-- > 0;) {
			t = (t << 8) | in[12 + 5 * i + b];
		}
		f->ts[i] = t;
	}
	return 0;
}
