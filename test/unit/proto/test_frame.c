/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * Stream framing: the decoder invariants of proto/PROTOCOL.md, on every golden vector, truncated
 * at every byte and with every bit flipped, fed in every chunking that matters.
 */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "ls_crc.h"
#include "ls_frame.h"
#include "vectors.h"

#define MAX_OUT    64
#define STREAM_MAX (8 * LS_FRAME_MAX_LEN)

struct result {
	size_t frames;
	size_t lens[MAX_OUT];
	uint8_t payload[MAX_OUT][LS_FRAME_MAX_PAYLOAD];
	size_t events[6]; /* count per rejection, indexed by -event */
	struct ls_frame_stats stats;
};

/* Feed @p len bytes in chunks of @p chunk (0 = all at once) and collect what comes out. */
static void run(const uint8_t *data, size_t len, size_t chunk, struct result *r)
{
	static struct ls_frame_decoder d;

	memset(r, 0, sizeof(*r));
	ls_frame_decoder_init(&d);
	size_t pos = 0;

	do {
		size_t n = chunk == 0 ? len - pos : (len - pos < chunk ? len - pos : chunk);
		const uint8_t *p = data + pos;

		pos += n;
		for (;;) {
			size_t used;
			struct ls_frame f;
			int ev = ls_frame_decoder_feed(&d, p, n, &used, &f);

			assert_true(used <= n);
			p += used;
			n -= used;
			if (ev == LS_FRAME_NEED_MORE) {
				assert_int_equal(n, 0);
				break;
			}
			if (ev == LS_FRAME_OK) {
				assert_true(r->frames < MAX_OUT);
				assert_true(f.len <= LS_FRAME_MAX_PAYLOAD);
				memcpy(r->payload[r->frames], f.payload, f.len);
				r->lens[r->frames++] = f.len;
			} else {
				assert_true(ev < 0 && ev >= -5);
				r->events[-ev]++;
			}
		}
	} while (pos < len);
	r->stats = d.stats;
}

static size_t vector_frame(size_t i, uint8_t *out)
{
	ls_envelope env;
	size_t len;

	assert_int_equal(ls_vector_frame(&ls_vectors[i], &env, out, LS_FRAME_MAX_LEN, &len), 0);
	return len;
}

static int is_v1(size_t i)
{
	return ls_vectors[i].frame_version == 0;
}

static void test_frame_round_trip_in_every_chunk_size(void **state)
{
	(void)state;
	static uint8_t stream[STREAM_MAX];
	static struct result r;
	size_t len = 0, n = 0, offsets[64], lens[64];

	for (size_t i = 0; i < ls_vectors_count; i++) {
		if (!is_v1(i)) {
			continue;
		}
		offsets[n] = len;
		lens[n] = vector_frame(i, stream + len);
		len += lens[n++];
	}
	size_t chunks[] = {0, 1, 2, 3, 7, 8, 9, 64, 1000};

	for (size_t c = 0; c < sizeof(chunks) / sizeof(chunks[0]); c++) {
		run(stream, len, chunks[c], &r);
		assert_int_equal(r.frames, n);
		for (size_t k = 0; k < n; k++) {
			assert_int_equal(r.lens[k], lens[k] - LS_FRAME_OVERHEAD);
			assert_memory_equal(r.payload[k], stream + offsets[k] + LS_FRAME_HEADER_LEN,
					    r.lens[k]);
		}
		assert_int_equal(r.stats.bytes_skipped, 0);
		assert_int_equal(r.stats.frames_ok, n);
	}
}

static void test_every_truncated_vector_is_rejected_and_the_next_frame_survives(void **state)
{
	(void)state;
	static uint8_t stream[2 * LS_FRAME_MAX_LEN], good[LS_FRAME_MAX_LEN];
	static struct result r;
	size_t good_len = vector_frame(3, good); /* 04-range-typical */

	for (size_t i = 0; i < ls_vectors_count; i++) {
		size_t flen = vector_frame(i, stream);

		for (size_t cut = 0; cut < flen; cut++) {
			memcpy(stream + cut, good, good_len);
			run(stream, cut + good_len, 0, &r);
			assert_int_equal(r.frames, 1);
			assert_int_equal(r.lens[0], good_len - LS_FRAME_OVERHEAD);
			assert_memory_equal(r.payload[0], good + LS_FRAME_HEADER_LEN, r.lens[0]);
			vector_frame(i, stream); /* restore the bytes the good frame overwrote */
		}
	}
}

static void test_every_bit_flip_is_rejected_and_the_next_frame_survives(void **state)
{
	(void)state;
	static uint8_t stream[2 * LS_FRAME_MAX_LEN], good[LS_FRAME_MAX_LEN];
	static struct result r;
	size_t good_len = vector_frame(7, good); /* 08-vio */

	for (size_t i = 0; i < ls_vectors_count; i++) {
		size_t flen = vector_frame(i, stream);

		memcpy(stream + flen, good, good_len);
		for (size_t bit = 0; bit < flen * 8; bit++) {
			stream[bit / 8] ^= (uint8_t)(1u << (bit % 8));
			run(stream, flen + good_len, 0, &r);
			/* The flipped frame never decodes; the good one always does, exactly once. */
			assert_int_equal(r.frames, 1);
			assert_int_equal(r.lens[0], good_len - LS_FRAME_OVERHEAD);
			assert_memory_equal(r.payload[0], good + LS_FRAME_HEADER_LEN, r.lens[0]);
			stream[bit / 8] ^= (uint8_t)(1u << (bit % 8));
		}
	}
}

static void test_garbage_before_a_frame_is_skipped_and_counted(void **state)
{
	(void)state;
	static uint8_t stream[LS_FRAME_MAX_LEN + 300];
	static struct result r;

	/* Garbage rich in magic bytes: every 'L' and "LS" must be rejected and skipped. */
	for (size_t i = 0; i < 300; i++) {
		stream[i] = (uint8_t) "LSxLLS\x01"[i % 7];
	}
	size_t len = vector_frame(0, stream + 300);

	run(stream, 300 + len, 1, &r);
	assert_int_equal(r.frames, 1);
	assert_int_equal(r.stats.bytes_skipped, 300);
}

static void test_oversize_header_is_rejected_and_the_next_frame_survives(void **state)
{
	(void)state;
	static uint8_t stream[64 + LS_FRAME_MAX_LEN];
	static struct result r;

	/* A well-formed header (good CRC) announcing one byte more than the maximum. */
	stream[0] = LS_FRAME_MAGIC0;
	stream[1] = LS_FRAME_MAGIC1;
	stream[2] = LS_FRAME_VERSION;
	stream[3] = 0;
	stream[4] = (uint8_t)((LS_FRAME_MAX_PAYLOAD + 1) & 0xFF);
	stream[5] = (uint8_t)((LS_FRAME_MAX_PAYLOAD + 1) >> 8);
	uint16_t c = ls_crc16(stream, 6);

	stream[6] = (uint8_t)c;
	stream[7] = (uint8_t)(c >> 8);
	size_t len = vector_frame(1, stream + 8);

	run(stream, 8 + len, 0, &r);
	assert_int_equal(r.events[-LS_FRAME_OVERSIZE], 1);
	assert_int_equal(r.stats.oversize, 1);
	assert_int_equal(r.frames, 1);
}

static void test_version_2_frame_is_reported_and_the_next_frame_survives(void **state)
{
	(void)state;
	static uint8_t stream[2 * LS_FRAME_MAX_LEN];
	static struct result r;
	size_t v2 = 0;

	for (size_t i = 0; i < ls_vectors_count; i++) {
		if (ls_vectors[i].frame_version == 2) {
			v2 = i;
		}
	}
	assert_int_not_equal(v2, 0);
	size_t len = vector_frame(v2, stream);

	len += vector_frame(2, stream + len);
	run(stream, len, 5, &r);
	assert_int_equal(r.events[-LS_FRAME_BAD_VERSION], 1);
	assert_int_equal(r.frames, 1);
}

static void test_frame_hidden_in_a_corrupt_frames_length_is_found(void **state)
{
	(void)state;
	static uint8_t stream[3 * LS_FRAME_MAX_LEN];
	static struct result r;

	/* A valid header claiming 1000 bytes, whose "payload" starts with a real frame. */
	assert_int_equal(ls_frame_write_header(LS_FRAME_VERSION, 1000, stream, 8), 8);
	size_t inner = vector_frame(3, stream + 8);

	memset(stream + 8 + inner, 0x55, 1000 + 4 - inner);
	run(stream, 8 + 1000 + 4, 0, &r);
	assert_int_equal(r.events[-LS_FRAME_BAD_PAYLOAD], 1);
	assert_int_equal(r.frames, 1);
	assert_int_equal(r.lens[0], inner - LS_FRAME_OVERHEAD);
}

static void test_incomplete_frame_does_not_hold_back_a_complete_one(void **state)
{
	(void)state;
	static uint8_t stream[2 * LS_FRAME_MAX_LEN];
	static struct result r;

	/* A sender reset mid-frame: a header claiming 1000 bytes, then a whole frame, then silence. */
	assert_int_equal(ls_frame_write_header(LS_FRAME_VERSION, 1000, stream, 8), 8);
	size_t inner = vector_frame(0, stream + 8);

	run(stream, 8 + inner, 0, &r);
	assert_int_equal(r.frames, 1);
	assert_int_equal(r.events[-LS_FRAME_TRUNCATED], 1);
	assert_int_equal(r.stats.truncated, 1);
	assert_int_equal(r.stats.bytes_skipped, 8);
}

static void test_largest_and_empty_payloads_decode(void **state)
{
	(void)state;
	static uint8_t payload[LS_FRAME_MAX_PAYLOAD], stream[2 * LS_FRAME_MAX_LEN];
	static struct result r;

	for (size_t i = 0; i < sizeof(payload); i++) {
		payload[i] = (uint8_t)(i ^ 0x4C);
	}
	int a = ls_frame_encode(payload, sizeof(payload), stream, sizeof(stream));
	int b = ls_frame_encode(NULL, 0, stream + a, sizeof(stream) - (size_t)a);

	assert_int_equal(a, LS_FRAME_MAX_LEN);
	assert_int_equal(b, LS_FRAME_OVERHEAD);
	run(stream, (size_t)a + (size_t)b, 0, &r);
	assert_int_equal(r.frames, 2);
	assert_int_equal(r.lens[0], LS_FRAME_MAX_PAYLOAD);
	assert_memory_equal(r.payload[0], payload, LS_FRAME_MAX_PAYLOAD);
	assert_int_equal(r.lens[1], 0);
}

static void test_encode_refuses_oversize_and_short_buffers(void **state)
{
	(void)state;
	static uint8_t buf[LS_FRAME_MAX_LEN + 8];

	assert_int_equal(ls_frame_encode(buf, LS_FRAME_MAX_PAYLOAD + 1, buf, sizeof(buf)),
			 -EMSGSIZE);
	assert_int_equal(ls_frame_encode(buf, 10, buf, 10 + LS_FRAME_OVERHEAD - 1), -ENOSPC);
	assert_int_equal(ls_frame_write_header(1, 0, buf, LS_FRAME_HEADER_LEN - 1), -ENOSPC);
}

static void test_event_names_are_distinct(void **state)
{
	(void)state;
	for (int a = -5; a <= 1; a++) {
		for (int b = a + 1; b <= 1; b++) {
			assert_string_not_equal(ls_frame_event_name(a), ls_frame_event_name(b));
		}
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_frame_round_trip_in_every_chunk_size),
		cmocka_unit_test(
			test_every_truncated_vector_is_rejected_and_the_next_frame_survives),
		cmocka_unit_test(test_every_bit_flip_is_rejected_and_the_next_frame_survives),
		cmocka_unit_test(test_garbage_before_a_frame_is_skipped_and_counted),
		cmocka_unit_test(test_oversize_header_is_rejected_and_the_next_frame_survives),
		cmocka_unit_test(test_version_2_frame_is_reported_and_the_next_frame_survives),
		cmocka_unit_test(test_frame_hidden_in_a_corrupt_frames_length_is_found),
		cmocka_unit_test(test_incomplete_frame_does_not_hold_back_a_complete_one),
		cmocka_unit_test(test_largest_and_empty_payloads_decode),
		cmocka_unit_test(test_encode_refuses_oversize_and_short_buffers),
		cmocka_unit_test(test_event_names_are_distinct),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
