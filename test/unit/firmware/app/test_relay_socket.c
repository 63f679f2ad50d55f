/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The tag's socket relay: a client on a UNIX socket gets a Hello and then one framed Envelope
 * per range, seq counting from 1; a client that never reads loses reports (counted) and the
 * publisher never blocks; TCP on an ephemeral port works the same.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <poll.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <netinet/in.h>
#include <arpa/inet.h>
#include <unistd.h>

#include <cmocka.h>

#include "ls_frame.h"
#include "ls_msg.h"
#include "relay_socket.h"

static int connect_unix(const char *path)
{
	struct sockaddr_un a;
	int fd = socket(AF_UNIX, SOCK_STREAM, 0);

	memset(&a, 0, sizeof(a));
	a.sun_family = AF_UNIX;
	snprintf(a.sun_path, sizeof(a.sun_path), "%s", path);
	assert_int_equal(connect(fd, (struct sockaddr *)&a, sizeof(a)), 0);
	return fd;
}

/* Read everything available (waiting up to 200 ms for the first byte) and decode the frames. */
static int read_envelopes(int fd, ls_envelope *out, int max)
{
	static struct ls_frame_decoder dec;
	uint8_t buf[4096];
	int n = 0;
	struct pollfd p = {.fd = fd, .events = POLLIN};

	ls_frame_decoder_init(&dec);
	while (poll(&p, 1, 200) > 0) {
		ssize_t r = recv(fd, buf, sizeof(buf), 0);
		const uint8_t *q = buf;
		size_t left = r > 0 ? (size_t)r : 0;

		if (r <= 0) {
			break;
		}
		for (;;) {
			size_t used;
			struct ls_frame f;
			int ev = ls_frame_decoder_feed(&dec, q, left, &used, &f);

			q += used;
			left -= used;
			if (ev == LS_FRAME_NEED_MORE) {
				break;
			}
			assert_int_equal(ev, LS_FRAME_OK);
			if (n < max) {
				assert_int_equal(ls_msg_decode(f.payload, f.len, &out[n]), 0);
			}
			n++;
		}
	}
	return n;
}

static void test_unix_client_gets_hello_then_ranges_in_sequence(void **state)
{
	(void)state;
	struct relay_socket rs;
	char path[64];
	static ls_envelope env[8];

	memset(env, 0, sizeof(env));

	snprintf(path, sizeof(path), "/tmp/lodestone-relay-test-%d.sock", (int)getpid());
	assert_int_equal(relay_socket_open(&rs, "", 7, NULL), -EINVAL);
	char spec[96];

	snprintf(spec, sizeof(spec), "unix:%s", path);
	assert_int_equal(relay_socket_open(&rs, spec, 256, NULL), 0);
	int fd = connect_unix(path);

	relay_socket_service(&rs, 1000);
	for (uint32_t i = 1; i <= 3; i++) {
		lodestone_v1_RangeReport r = lodestone_v1_RangeReport_init_zero;

		r.tag_id = 256;
		r.beacon_id = i;
		r.seq = 10 + i;
		r.range_mm = (int32_t)(1000 * i);
		r.has_quality = true;
		r.quality.rx_power_dbm = -80.0f;
		assert_int_equal(rs.relay.ops->publish(rs.relay.ctx, &r, 2000 + i), 0);
	}
	int n = read_envelopes(fd, env, 8);

	assert_int_equal(n, 4);
	assert_int_equal(env[0].seq, 1);
	assert_int_equal(env[0].which_body, lodestone_v1_Envelope_hello_tag);
	assert_string_equal(env[0].body.hello.device_id, "tag-256");
	assert_int_equal(env[0].body.hello.capabilities, lodestone_v1_Capability_CAPABILITY_RANGES);
	for (int i = 1; i <= 3; i++) {
		assert_int_equal(env[i].seq, (uint32_t)i + 1);
		assert_int_equal(env[i].which_body, lodestone_v1_Envelope_range_tag);
		assert_int_equal(env[i].body.range.beacon_id, (uint32_t)i);
		assert_int_equal(env[i].body.range.range_mm, 1000 * i);
		assert_int_equal(env[i].sent_us, (uint64_t)(2000 + i));
		assert_float_equal(env[i].body.range.quality.rx_power_dbm, -80.0f, 0.0f);
	}
	close(fd);
	relay_socket_service(&rs, 3000);
	assert_int_equal(rs.stats.closed, 1);
	relay_socket_close(&rs);
	assert_int_equal(access(path, F_OK), -1); /* the socket file is gone */
}

static void test_slow_client_loses_reports_and_publish_never_blocks(void **state)
{
	(void)state;
	struct relay_socket rs;
	char path[64], spec[96];

	snprintf(path, sizeof(path), "/tmp/lodestone-relay-slow-%d.sock", (int)getpid());
	snprintf(spec, sizeof(spec), "unix:%s", path);
	assert_int_equal(relay_socket_open(&rs, spec, 9, NULL), 0);
	int fd = connect_unix(path);

	relay_socket_service(&rs, 0);
	lodestone_v1_RangeReport r = lodestone_v1_RangeReport_init_zero;

	r.tag_id = 9;
	r.has_quality = true;
	for (int i = 0; i < 50000; i++) {
		r.seq = (uint32_t)i;
		assert_int_equal(rs.relay.ops->publish(rs.relay.ctx, &r, (uint64_t)i), 0);
	}
	assert_true(rs.stats.dropped > 0);
	assert_true(rs.stats.sent > 10);
	/* What the client does read is intact and in order. */
	static ls_envelope env[64];

	memset(env, 0, sizeof(env));
	int n = read_envelopes(fd, env, 64);

	assert_true(n > 10);
	for (int i = 1; i < 64 && i < n; i++) {
		assert_int_equal(env[i].seq, (uint32_t)i + 1);
	}
	close(fd);
	relay_socket_close(&rs);
}

static void test_tcp_on_an_ephemeral_port(void **state)
{
	(void)state;
	struct relay_socket rs;
	struct sockaddr_in a;
	ls_envelope env[2];

	memset(env, 0, sizeof(env));
	assert_int_equal(relay_socket_open(&rs, "tcp:127.0.0.1:0", 9, NULL), 0);
	int port = relay_socket_port(&rs);

	assert_true(port > 0);
	int fd = socket(AF_INET, SOCK_STREAM, 0);

	memset(&a, 0, sizeof(a));
	a.sin_family = AF_INET;
	a.sin_port = htons((uint16_t)port);
	a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	assert_int_equal(connect(fd, (struct sockaddr *)&a, sizeof(a)), 0);
	relay_socket_service(&rs, 0);
	assert_int_equal(read_envelopes(fd, env, 2), 1);
	assert_int_equal(env[0].which_body, lodestone_v1_Envelope_hello_tag);
	close(fd);
	relay_socket_close(&rs);
}

static void test_bad_specs_are_refused(void **state)
{
	(void)state;
	struct relay_socket rs;

	assert_int_equal(relay_socket_open(&rs, "udp:1.2.3.4:5", 1, NULL), -EINVAL);
	assert_int_equal(relay_socket_open(&rs, "tcp:nocolon", 1, NULL), -EINVAL);
	assert_int_equal(relay_socket_open(&rs, "unix:", 1, NULL), -EINVAL);
	/* A regular file where the socket should be is never deleted. */
	char path[64];

	snprintf(path, sizeof(path), "/tmp/lodestone-relay-file-%d", (int)getpid());
	FILE *f = fopen(path, "w");

	assert_non_null(f);
	fclose(f);
	char spec[96];

	snprintf(spec, sizeof(spec), "unix:%s", path);
	assert_int_equal(relay_socket_open(&rs, spec, 1, NULL), -EEXIST);
	assert_int_equal(access(path, F_OK), 0);
	unlink(path);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_unix_client_gets_hello_then_ranges_in_sequence),
		cmocka_unit_test(test_slow_client_loses_reports_and_publish_never_blocks),
		cmocka_unit_test(test_tcp_on_an_ephemeral_port),
		cmocka_unit_test(test_bad_specs_are_refused),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
