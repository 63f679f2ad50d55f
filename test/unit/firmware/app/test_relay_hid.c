/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The tag's USB HID relay (firmware/app/relay_hid.h) writing to a FIFO that stands in for the
 * gadget's /dev/hidg0: a node that is not there yet, the hello that opens every stream, 64-byte
 * reports the host decodes, the bounded queue when the host does not poll, and a host that
 * goes away (EPIPE here, ESHUTDOWN on a gadget) and comes back to a new stream.
 */
#define _GNU_SOURCE /* F_SETPIPE_SZ */
#include <errno.h>
#include <fcntl.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "ls_link.h"
#include "relay_hid.h"

static lodestone_v1_RangeReport rep(uint32_t seq)
{
	lodestone_v1_RangeReport r = lodestone_v1_RangeReport_init_zero;

	r.tag_id = 256;
	r.beacon_id = 1 + seq % 4;
	r.seq = seq;
	r.range_mm = (int32_t)(1000 + seq);
	r.has_quality = true;
	r.quality.rx_power_dbm = -80.0f;
	return r;
}

/* Read every whole report waiting on @p fd; their envelopes into @p out. */
static size_t take(int fd, ls_envelope *out, size_t cap)
{
	uint8_t b[LS_HID_REPORT_LEN];
	size_t n = 0;

	while (n < cap && read(fd, b, sizeof(b)) == (ssize_t)sizeof(b)) {
		assert_int_equal(ls_hid_decode(b, sizeof(b), &out[n]), 0);
		n++;
	}
	return n;
}

static void test_streams_start_with_hello_and_count_up(void **state)
{
	(void)state;
	static struct relay_hid r;
	static ls_envelope got[256];
	char dir[] = "/tmp/lodestone-hidg-XXXXXX", path[64];
	struct lg log;
	uint64_t now = 5000000;

	signal(SIGPIPE, SIG_IGN);
	lg_init(&log, -1, LG_ERR, "t");
	assert_non_null(mkdtemp(dir));
	snprintf(path, sizeof(path), "%s/hidg0", dir);
	/* The gadget is not set up yet: open succeeds, reports are counted as host-absent. */
	assert_int_equal(relay_hid_open(&r, path, 256, &log), 0);
	lodestone_v1_RangeReport x = rep(1);

	assert_int_equal(r.relay.ops->publish(r.relay.ctx, &x, now), 0);
	assert_int_equal(r.stats.host_absent, 1);
	/* The node appears (a FIFO with a reader stands in for hidg0); the relay finds it. */
	assert_int_equal(mkfifo(path, 0600), 0);
	int rd = open(path, O_RDONLY | O_NONBLOCK);

	assert_true(rd >= 0);
	relay_hid_service(&r, now + RELAY_HID_RETRY_US);
	assert_true(r.fd >= 0);
	for (uint32_t k = 2; k <= 4; k++) {
		x = rep(k);
		assert_int_equal(r.relay.ops->publish(r.relay.ctx, &x, now), 0);
	}
	size_t n = take(rd, got, 256);

	assert_int_equal(n, 4);
	assert_int_equal(got[0].which_body, lodestone_v1_Envelope_hello_tag);
	assert_string_equal(got[0].body.hello.device_id, "tag-256");
	for (uint32_t i = 0; i < 4; i++) {
		assert_int_equal(got[i].seq, i + 1);
	}
	assert_int_equal(got[3].body.range.range_mm, 1004);
	/* A host that stops polling: the pipe holds 64 reports, the ring 16; the rest is
	 * dropped and counted, never blocking. */
	assert_true(fcntl(rd, F_SETPIPE_SZ, 4096) >= 4096);
	uint64_t sent0 = r.stats.sent;

	for (uint32_t k = 0; k < 200; k++) {
		x = rep(100 + k);
		assert_int_equal(r.relay.ops->publish(r.relay.ctx, &x, now), 0);
	}
	assert_int_equal(r.stats.sent - sent0 + r.len + r.stats.dropped_full, 200);
	assert_int_equal(r.len, RELAY_HID_QUEUE);
	assert_true(r.stats.dropped_full > 0);
	n = take(rd, got, 256);
	assert_int_equal(n, r.stats.sent - sent0);
	relay_hid_service(&r, now); /* the ring drains once the host polls again */
	n = take(rd, got, 256);
	assert_int_equal(n, RELAY_HID_QUEUE);
	/* Numbered in order; the drops show as one gap. */
	assert_true(got[n - 1].seq > got[0].seq);
	/* The host goes away: what waits is stale; when it is back, a new stream. */
	close(rd);
	x = rep(500);
	assert_int_equal(r.relay.ops->publish(r.relay.ctx, &x, now), 0);
	assert_false(r.host_present);
	rd = open(path, O_RDONLY | O_NONBLOCK);
	assert_true(rd >= 0);
	relay_hid_service(&r, now + 2 * (uint64_t)RELAY_HID_RETRY_US);
	x = rep(501);
	assert_int_equal(
		r.relay.ops->publish(r.relay.ctx, &x, now + 2 * (uint64_t)RELAY_HID_RETRY_US), 0);
	n = take(rd, got, 256);
	assert_int_equal(n, 2);
	assert_int_equal(got[0].which_body, lodestone_v1_Envelope_hello_tag);
	assert_int_equal(got[0].seq, 1);
	assert_int_equal(got[1].seq, 2);
	assert_int_equal(got[1].body.range.seq, 501);
	assert_true(r.stats.streams >= 2);
	relay_hid_close(&r);
	close(rd);
	unlink(path);
	rmdir(dir);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_streams_start_with_hello_and_count_up),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
