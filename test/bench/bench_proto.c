/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * Protocol benchmark: decode a stream of golden frames (framing + Envelope) and compare with a
 * baseline measured in the same run: CRC-32C over the same bytes, the least work any checked
 * framing must do. Prints one JSON object.
 *
 *   bench_proto [ITERATIONS [decode-only]]   ITERATIONS passes over the stream (default 2000);
 *                                            decode-only skips the baseline loop
 * With ITERATIONS = 0 it only builds the stream: scripts/bench.sh subtracts that run's
 * instruction count (callgrind) from a real run's to get instructions per frame.
 */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "ls_crc.h"
#include "ls_frame.h"
#include "ls_msg.h"
#include "vectors.h"

static double now_s(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int main(int argc, char **argv)
{
	static uint8_t stream[64 * LS_FRAME_MAX_LEN];
	static struct ls_frame_decoder d;
	size_t len = 0, frames = 0;
	long iters = argc > 1 ? strtol(argv[1], NULL, 10) : 2000;

	for (size_t i = 0; i < ls_vectors_count; i++) {
		ls_envelope env;
		size_t n;

		if (ls_vectors[i].frame_version != 0) {
			continue;
		}
		if (ls_vector_frame(&ls_vectors[i], &env, stream + len, sizeof(stream) - len, &n)) {
			return 1;
		}
		len += n;
		frames++;
	}
	uint64_t decoded = 0;
	double t0 = now_s();

	for (long it = 0; it < iters; it++) {
		const uint8_t *p = stream;
		size_t left = len;

		ls_frame_decoder_init(&d);
		for (;;) {
			size_t used;
			struct ls_frame f;
			int ev = ls_frame_decoder_feed(&d, p, left, &used, &f);

			p += used;
			left -= used;
			if (ev == LS_FRAME_NEED_MORE) {
				break;
			}
			ls_envelope env;

			if (ev == LS_FRAME_OK && ls_msg_decode(f.payload, f.len, &env) == 0) {
				decoded++;
			}
		}
	}
	double t1 = now_s();
	volatile uint32_t sink = 0;

	for (long it = 0; argc <= 2 && it < iters; it++) {
		sink ^= ls_crc32c(stream, len);
	}
	double t2 = now_s();
	double n = (double)iters * (double)frames;

	if (iters > 0 && decoded != (uint64_t)n) {
		fprintf(stderr, "bench_proto: decoded %llu of %.0f frames\n",
			(unsigned long long)decoded, n);
		return 1;
	}
	printf("{\"frames_per_pass\":%zu,\"bytes_per_pass\":%zu,\"passes\":%ld,"
	       "\"decode_ns_per_frame\":%.1f,\"baseline_crc32c_ns_per_frame\":%.1f,"
	       "\"decode_vs_baseline\":%.2f}\n",
	       frames, len, iters, n > 0 ? (t1 - t0) * 1e9 / n : 0.0,
	       n > 0 ? (t2 - t1) * 1e9 / n : 0.0, t2 > t1 ? (t1 - t0) / (t2 - t1) : 0.0);
	return 0;
}
