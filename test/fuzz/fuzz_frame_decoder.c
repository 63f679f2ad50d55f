/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * libFuzzer: arbitrary bytes into the stream decoder, in chunk sizes the input itself chooses,
 * and every frame that comes out into the Envelope decoder and the JSON printer. Invariants
 * checked beyond "no crash, no over-read": progress (every call consumes or emits), frames within
 * the protocol maximum, a decoded Envelope re-encodes, and the statistics add up.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include "ls_frame.h"
#include "ls_msg.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static struct ls_frame_decoder dec;
static char json[8192];
static uint8_t reenc[LS_FRAME_MAX_LEN];

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (size < 1) {
		return 0;
	}
	/* First byte: chunk size for feeding (1..256), so short reads are explored too. */
	size_t chunk = (size_t)data[0] + 1;
	const uint8_t *p = data + 1;
	size_t left = size - 1;
	uint64_t events = 0, frames = 0;

	ls_frame_decoder_init(&dec);
	while (left > 0 || events == 0) {
		size_t n = left < chunk ? left : chunk;
		const uint8_t *q = p;
		size_t qn = n;

		p += n;
		left -= n;
		for (;;) {
			size_t used;
			struct ls_frame f;
			int ev = ls_frame_decoder_feed(&dec, q, qn, &used, &f);

			if (used > qn) {
				abort();
			}
			q += used;
			qn -= used;
			events++;
			if (ev == LS_FRAME_NEED_MORE) {
				if (qn != 0) {
					abort();
				}
				break;
			}
			if (ev != LS_FRAME_OK) {
				continue;
			}
			frames++;
			if (f.len > LS_FRAME_MAX_PAYLOAD) {
				abort();
			}
			ls_envelope env;
			size_t len;

			if (ls_msg_decode(f.payload, f.len, &env) == 0) {
				(void)ls_msg_to_json(&env, json, sizeof(json));
				if (ls_msg_encode(&env, reenc, sizeof(reenc), &len) != 0) {
					abort();
				}
			}
		}
		if (left == 0) {
			break;
		}
	}
	if (dec.stats.frames_ok != frames) {
		abort();
	}
	return 0;
}
