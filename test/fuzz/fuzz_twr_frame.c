/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * libFuzzer: arbitrary bytes as a received UWB frame, into the frame decoder and into a tag's
 * and a beacon's TWR core in every state a frame can meet. Invariants beyond "no crash, no
 * over-read": an accepted frame re-encodes to the same bytes; the core never produces a range
 * from junk alone; its counters add up to the frames it was handed.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "twr.h"
#include "twr_frame.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void feed_core(enum twr_role role, const uint8_t *data, size_t size)
{
	struct twr_config c;
	struct twr t;
	struct twr_output out;
	uint64_t next;
	struct twr_input in;

	memset(&c, 0, sizeof(c));
	c.role = role;
	c.pan_id = 0xDECA;
	c.addr = role == TWR_ROLE_TAG ? 0x100 : 1;
	c.reply_us = 600;
	c.resp_timeout_us = 700;
	c.final_timeout_us = 700;
	c.report_timeout_us = 900;
	c.exchange_us = 2500;
	c.frame_us = 200;
	c.backstop_us = 2000;
	c.channel = 2;
	c.prf_mhz = 64;
	c.beacons[0] = 1;
	c.n_beacons = 1;
	c.slot_count = 1;
	if (twr_init(&t, &c) != 0) {
		abort();
	}
	memset(&in, 0, sizeof(in));
	in.now_us = 1000;
	if (twr_on_event(&t, TWR_EV_START, &in, &out, &next) != 0) {
		abort();
	}
	/* Walk a tag to each waiting state and hand it the junk there. */
	for (int step = 0; step < 3; step++) {
		in.now_us += 10;
		in.ts = 12345678;
		in.frame = data;
		in.len = size;
		in.rx_power_dbm = -80.0f;
		if (twr_on_event(&t, TWR_EV_RX_FRAME, &in, &out, &next) != 0) {
			abort();
		}
		if (out.range && role == TWR_ROLE_TAG) {
			abort(); /* a range needs a POLL sent and a RESPONSE first */
		}
		in.frame = NULL;
		in.len = 0;
		if (twr_on_event(&t, TWR_EV_TX_DONE, &in, &out, &next) != 0) {
			abort();
		}
	}
	const struct twr_stats *s = &t.stats;
	const uint32_t refused = s->malformed + s->unknown_type + s->foreign_pan + s->not_for_us;

	/* Every frame handed in is counted once; refusals are a subset of them. */
	if (s->frames != 3 || refused > s->frames) {
		abort();
	}
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct twr_frame f;
	uint8_t out[TWR_FRAME_MAX_LEN];
	size_t len;

	if (twr_frame_decode(data, size, &f) == 0) {
		if (twr_frame_encode(&f, out, sizeof(out), &len) != 0 || len != size ||
		    memcmp(out, data, size) != 0) {
			abort();
		}
	}
	feed_core(TWR_ROLE_TAG, data, size);
	feed_core(TWR_ROLE_BEACON, data, size);
	return 0;
}
