/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The tag's GATT server core (firmware/ble/gatt_server.h) against the ATT and GATT rules of
 * the Core specification v5.3 (Vol 3 Parts F and G) and the layout in proto/PROTOCOL.md:
 * discovery as a phone does it, MTU negotiation, every error path, notifications that never
 * exceed MTU - 3, config writes accepted or refused. Runs natively and as ARMv6 code.
 */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "gatt_server.h"
#include "ls_link.h"
#include "ls_msg.h"

struct rsp {
	uint8_t b[LS_ATT_MTU_MAX];
	size_t n;
};

static struct rsp req(struct gatt_server *s, const uint8_t *pdu, size_t len)
{
	struct rsp r;

	memset(&r, 0, sizeof(r));
	r.n = gatt_server_handle(s, pdu, len, r.b, sizeof(r.b));
	assert_true(r.n <= s->mtu || pdu[0] == LS_ATT_MTU_REQ);
	return r;
}

static uint16_t rd16(const uint8_t *p)
{
	return (uint16_t)(p[0] | (p[1] << 8));
}

static void assert_error(const struct rsp *r, uint8_t op, uint16_t h, uint8_t code)
{
	assert_int_equal(r->n, 5);
	assert_int_equal(r->b[0], LS_ATT_ERROR_RSP);
	assert_int_equal(r->b[1], op);
	assert_int_equal(rd16(r->b + 2), h);
	assert_int_equal(r->b[4], code);
}

static void mtu(struct gatt_server *s, uint16_t client)
{
	uint8_t p[3] = {LS_ATT_MTU_REQ, (uint8_t)client, (uint8_t)(client >> 8)};
	struct rsp r = req(s, p, 3);

	assert_int_equal(r.n, 3);
	assert_int_equal(r.b[0], LS_ATT_MTU_RSP);
	assert_int_equal(rd16(r.b + 1), LS_ATT_MTU_MAX);
}

static void test_mtu_is_the_smaller_of_both_and_never_below_23(void **state)
{
	(void)state;
	struct gatt_server s;

	gatt_server_init(&s, "lodestone-tag-256");
	assert_int_equal(s.mtu, LS_ATT_MTU_DEFAULT);
	mtu(&s, 185); /* iOS */
	assert_int_equal(s.mtu, 185);
	mtu(&s, 517); /* Android's maximum */
	assert_int_equal(s.mtu, LS_ATT_MTU_MAX);
	mtu(&s, 5);
	assert_int_equal(s.mtu, LS_ATT_MTU_DEFAULT);
	/* A reconnection starts over. */
	mtu(&s, 100);
	gatt_server_connect(&s);
	assert_int_equal(s.mtu, LS_ATT_MTU_DEFAULT);
}

/* Discovery as a client does it; returns the handles found. */
static void discover(struct gatt_server *s, uint16_t *range, uint16_t *cccd, uint16_t *config,
		     uint16_t *stats)
{
	uint8_t p[32];
	struct rsp r;

	/* Find By Type Value: the Lodestone primary service. */
	p[0] = LS_ATT_FIND_BY_TYPE_REQ;
	p[1] = 1;
	p[2] = 0;
	p[3] = 0xFF;
	p[4] = 0xFF;
	p[5] = 0x00;
	p[6] = 0x28;
	memcpy(p + 7, ls_gatt_service_uuid, 16);
	r = req(s, p, 23);
	assert_int_equal(r.b[0], LS_ATT_FIND_BY_TYPE_RSP);
	assert_int_equal(r.n, 5);
	uint16_t start = rd16(r.b + 1), end = rd16(r.b + 3);

	assert_true(start < end);
	*range = *cccd = *config = *stats = 0;
	/* Read By Type 0x2803 over the service until Attribute Not Found. */
	for (uint16_t h = start;;) {
		uint8_t q[7] = {LS_ATT_READ_BY_TYPE_REQ,
				(uint8_t)h,
				(uint8_t)(h >> 8),
				(uint8_t)end,
				(uint8_t)(end >> 8),
				0x03,
				0x28};

		r = req(s, q, 7);
		if (r.b[0] == LS_ATT_ERROR_RSP) {
			assert_int_equal(r.b[4], LS_ATT_E_NOT_FOUND);
			break;
		}
		assert_int_equal(r.b[0], LS_ATT_READ_BY_TYPE_RSP);
		assert_int_equal(r.b[1], 21); /* handle + props + value handle + 128-bit UUID */
		uint16_t last = 0;

		for (size_t off = 2; off + 21 <= r.n; off += 21) {
			uint16_t vh = rd16(r.b + off + 3);
			const uint8_t *u = r.b + off + 5;

			last = rd16(r.b + off);
			if (memcmp(u, ls_gatt_range_uuid, 16) == 0) {
				assert_int_equal(r.b[off + 2], LS_GATT_PROP_NOTIFY);
				*range = vh;
			} else if (memcmp(u, ls_gatt_config_uuid, 16) == 0) {
				assert_int_equal(r.b[off + 2],
						 LS_GATT_PROP_READ | LS_GATT_PROP_WRITE);
				*config = vh;
			} else if (memcmp(u, ls_gatt_stats_uuid, 16) == 0) {
				*stats = vh;
			}
		}
		h = (uint16_t)(last + 1u);
	}
	/* Find Information after the range value: its CCCD. */
	uint8_t f[5] = {LS_ATT_FIND_INFO_REQ, (uint8_t)(*range + 1), 0, (uint8_t)(*config - 2), 0};

	r = req(s, f, 5);
	assert_int_equal(r.b[0], LS_ATT_FIND_INFO_RSP);
	assert_int_equal(r.b[1], 1); /* 16-bit UUIDs */
	assert_int_equal(rd16(r.b + 4), LS_UUID_CCCD);
	*cccd = rd16(r.b + 2);
}

static void test_discovery_finds_the_documented_layout(void **state)
{
	(void)state;
	struct gatt_server s;
	uint16_t range, cccd, config, stats;

	gatt_server_init(&s, "lodestone-tag-256");
	mtu(&s, 247);
	discover(&s, &range, &cccd, &config, &stats);
	/* PROTOCOL.md lists these handles; clients must not rely on them, but they are stable. */
	assert_int_equal(range, GATT_H_RANGE);
	assert_int_equal(cccd, GATT_H_RANGE_CCCD);
	assert_int_equal(config, GATT_H_CONFIG);
	assert_int_equal(stats, GATT_H_STATS);
}

static void test_discovery_works_at_the_default_mtu(void **state)
{
	(void)state;
	struct gatt_server s;
	uint16_t range, cccd, config, stats;

	/* At MTU 23 only one 21-byte characteristic fits per response: still all found. */
	gatt_server_init(&s, "t");
	discover(&s, &range, &cccd, &config, &stats);
	assert_int_equal(range, GATT_H_RANGE);
	assert_int_equal(stats, GATT_H_STATS);
}

static void test_primary_services_by_group_type(void **state)
{
	(void)state;
	struct gatt_server s;
	uint8_t p[7] = {LS_ATT_READ_BY_GROUP_REQ, 1, 0, 0xFF, 0xFF, 0x00, 0x28};
	struct rsp r;

	gatt_server_init(&s, "t");
	mtu(&s, 247);
	r = req(&s, p, 7);
	/* GAP and GATT first (16-bit UUIDs, 6-byte entries); the 128-bit one needs a new request. */
	assert_int_equal(r.b[0], LS_ATT_READ_BY_GROUP_RSP);
	assert_int_equal(r.b[1], 6);
	assert_int_equal(r.n, 2 + 2 * 6);
	assert_int_equal(rd16(r.b + 2), GATT_H_GAP);
	assert_int_equal(rd16(r.b + 4), GATT_H_APPEARANCE);
	assert_int_equal(rd16(r.b + 6), LS_UUID_GAP_SERVICE);
	p[1] = GATT_H_GATT + 1;
	r = req(&s, p, 7);
	assert_int_equal(r.b[1], 20);
	assert_int_equal(rd16(r.b + 4), GATT_H_LAST);
	assert_memory_equal(r.b + 6, ls_gatt_service_uuid, 16);
	/* Secondary services: none. Other group types: unsupported. */
	p[1] = 1;
	p[5] = 0x01;
	r = req(&s, p, 7);
	assert_error(&r, LS_ATT_READ_BY_GROUP_REQ, 1, LS_ATT_E_NOT_FOUND);
	p[5] = 0x03;
	r = req(&s, p, 7);
	assert_error(&r, LS_ATT_READ_BY_GROUP_REQ, 1, LS_ATT_E_UNSUPPORTED_GROUP);
}

static void test_bad_requests_get_the_specified_errors(void **state)
{
	(void)state;
	struct gatt_server s;
	struct rsp r;

	gatt_server_init(&s, "t");
	/* Start handle 0, start above end: Invalid Handle (§3.4.3.1). */
	uint8_t fi[5] = {LS_ATT_FIND_INFO_REQ, 0, 0, 5, 0};

	r = req(&s, fi, 5);
	assert_error(&r, LS_ATT_FIND_INFO_REQ, 0, LS_ATT_E_INVALID_HANDLE);
	fi[1] = 6;
	fi[3] = 5;
	r = req(&s, fi, 5);
	assert_error(&r, LS_ATT_FIND_INFO_REQ, 6, LS_ATT_E_INVALID_HANDLE);
	/* Beyond the table: Attribute Not Found. */
	fi[1] = 0x40;
	fi[3] = 0x50;
	r = req(&s, fi, 5);
	assert_error(&r, LS_ATT_FIND_INFO_REQ, 0x40, LS_ATT_E_NOT_FOUND);
	/* Truncated PDU: Invalid PDU. */
	r = req(&s, fi, 3);
	assert_error(&r, LS_ATT_FIND_INFO_REQ, 0, LS_ATT_E_INVALID_PDU);
	/* Read of a handle that does not exist, and of the notify-only range value. */
	uint8_t rd[3] = {LS_ATT_READ_REQ, 0x99, 0};

	r = req(&s, rd, 3);
	assert_error(&r, LS_ATT_READ_REQ, 0x99, LS_ATT_E_INVALID_HANDLE);
	rd[1] = GATT_H_RANGE;
	r = req(&s, rd, 3);
	assert_error(&r, LS_ATT_READ_REQ, GATT_H_RANGE, LS_ATT_E_READ_NOT_PERMITTED);
	/* Write to a read-only attribute. */
	uint8_t wr[5] = {LS_ATT_WRITE_REQ, GATT_H_NAME, 0, 'x', 'y'};

	r = req(&s, wr, 5);
	assert_error(&r, LS_ATT_WRITE_REQ, GATT_H_NAME, LS_ATT_E_WRITE_NOT_PERMITTED);
	/* CCCD values are 2 bytes. */
	uint8_t cc[6] = {LS_ATT_WRITE_REQ, GATT_H_RANGE_CCCD, 0, 1, 0, 0};

	r = req(&s, cc, 6);
	assert_error(&r, LS_ATT_WRITE_REQ, GATT_H_RANGE_CCCD, LS_ATT_E_INVALID_LENGTH);
	/* An unknown request gets Request Not Supported; an unknown command nothing (§3.3). */
	uint8_t unk[3] = {0x20, 1, 0};

	r = req(&s, unk, 3);
	assert_error(&r, 0x20, 0, LS_ATT_E_REQ_NOT_SUPPORTED);
	unk[0] = 0x60;
	r = req(&s, unk, 3);
	assert_int_equal(r.n, 0);
	/* Blob read past the end. */
	uint8_t blob[5] = {LS_ATT_READ_BLOB_REQ, GATT_H_NAME, 0, 50, 0};

	r = req(&s, blob, 5);
	assert_error(&r, LS_ATT_READ_BLOB_REQ, GATT_H_NAME, LS_ATT_E_INVALID_OFFSET);
	assert_int_equal(s.stats.errors, 10); /* one per error response above */
}

static void test_long_name_reads_in_blobs(void **state)
{
	(void)state;
	struct gatt_server s;
	const char *name = "lodestone-tag-with-a-long-name-x";
	uint8_t rd[3] = {LS_ATT_READ_REQ, GATT_H_NAME, 0};
	char got[64] = "";
	struct rsp r;

	gatt_server_init(&s, name);
	r = req(&s, rd, 3);
	assert_int_equal(r.n, LS_ATT_MTU_DEFAULT); /* a full PDU: the client goes on with blobs */
	memcpy(got, r.b + 1, r.n - 1);
	uint8_t blob[5] = {LS_ATT_READ_BLOB_REQ, GATT_H_NAME, 0, (uint8_t)(r.n - 1), 0};

	r = req(&s, blob, 5);
	assert_int_equal(r.b[0], LS_ATT_READ_BLOB_RSP);
	memcpy(got + LS_ATT_MTU_DEFAULT - 1, r.b + 1, r.n - 1);
	assert_string_equal(got, name);
}

static ls_envelope range_env(void)
{
	ls_envelope e;

	memset(&e, 0, sizeof(e));
	e.sent_us = 1000;
	e.which_body = lodestone_v1_Envelope_range_tag;
	e.body.range.tag_id = 256;
	e.body.range.beacon_id = 2;
	e.body.range.seq = 9;
	e.body.range.range_mm = 3456;
	e.body.range.has_quality = true;
	e.body.range.quality.rx_power_dbm = -80;
	return e;
}

static void test_notifications_need_the_cccd_and_number_the_stream(void **state)
{
	(void)state;
	struct gatt_server s;
	uint8_t pdu[LS_ATT_MTU_MAX];
	size_t n;
	ls_envelope e = range_env(), back;

	gatt_server_init(&s, "t");
	mtu(&s, 185);
	assert_int_equal(gatt_server_notify(&s, &e, pdu, sizeof(pdu), &n), -ENOTCONN);
	assert_int_equal(s.stats.dropped_off, 1);
	uint8_t cc[5] = {LS_ATT_WRITE_REQ, GATT_H_RANGE_CCCD, 0, 1, 0};
	struct rsp r = req(&s, cc, 5);

	assert_int_equal(r.b[0], LS_ATT_WRITE_RSP);
	for (uint32_t k = 1; k <= 3; k++) {
		assert_int_equal(gatt_server_notify(&s, &e, pdu, sizeof(pdu), &n), 0);
		assert_int_equal(pdu[0], LS_ATT_NOTIFY);
		assert_int_equal(rd16(pdu + 1), GATT_H_RANGE);
		assert_true(n <= (size_t)s.mtu);
		assert_int_equal(ls_msg_decode(pdu + 3, n - 3, &back), 0);
		assert_int_equal(back.seq, k);
		assert_int_equal(back.body.range.range_mm, 3456);
	}
	/* The CCCD reads back; turning it off stops notifications. */
	uint8_t rd[3] = {LS_ATT_READ_REQ, GATT_H_RANGE_CCCD, 0};

	r = req(&s, rd, 3);
	assert_int_equal(r.n, 3);
	assert_int_equal(r.b[1], 1);
	cc[3] = 0;
	(void)req(&s, cc, 5);
	assert_int_equal(gatt_server_notify(&s, &e, pdu, sizeof(pdu), &n), -ENOTCONN);
}

static void test_a_message_longer_than_mtu_minus_3_is_dropped_not_split(void **state)
{
	(void)state;
	struct gatt_server s;
	uint8_t pdu[LS_ATT_MTU_MAX];
	size_t n, len;
	ls_envelope e = range_env();
	uint8_t enc[256];

	gatt_server_init(&s, "t");
	s.notify_on = true;
	assert_int_equal(ls_msg_encode(&e, enc, sizeof(enc), &len), 0);
	/* At the default MTU (20 bytes of value) a range envelope does not fit. */
	assert_true(len + 1 > LS_ATT_MTU_DEFAULT - 3);
	assert_int_equal(gatt_server_notify(&s, &e, pdu, sizeof(pdu), &n), -EMSGSIZE);
	assert_int_equal(s.stats.dropped_mtu, 1);
	assert_int_equal(s.seq, 0); /* no seq used up: the next one that fits is seq 1 */
	mtu(&s, LS_ATT_MTU_MIN_RELAY);
	assert_int_equal(gatt_server_notify(&s, &e, pdu, sizeof(pdu), &n), 0);
	assert_true(n <= LS_ATT_MTU_MIN_RELAY);
}

struct cfg_ctx {
	int calls;
	uint32_t version;
	int verdict;
};

static int on_config(void *ctx, const lodestone_v1_BeaconConfig *c)
{
	struct cfg_ctx *k = ctx;

	k->calls++;
	k->version = c->config_version;
	return k->verdict;
}

static size_t config_write(struct gatt_server *s, const lodestone_v1_BeaconConfig *c, struct rsp *r)
{
	ls_envelope e;
	uint8_t p[LS_ATT_MTU_MAX];
	size_t n;

	memset(&e, 0, sizeof(e));
	e.which_body = lodestone_v1_Envelope_beacon_config_tag;
	e.body.beacon_config = *c;
	p[0] = LS_ATT_WRITE_REQ;
	p[1] = GATT_H_CONFIG;
	p[2] = 0;
	assert_int_equal(ls_msg_encode(&e, p + 3, sizeof(p) - 3, &n), 0);
	*r = req(s, p, n + 3);
	return r->n;
}

static void test_config_reads_back_what_was_accepted_and_refusals_change_nothing(void **state)
{
	(void)state;
	struct gatt_server s;
	struct cfg_ctx k = {0, 0, 0};
	lodestone_v1_BeaconConfig now = lodestone_v1_BeaconConfig_init_zero, next = now, back;
	struct rsp r;
	ls_envelope e;

	gatt_server_init(&s, "t");
	mtu(&s, 247);
	s.on_config = on_config;
	s.on_config_ctx = &k;
	now.id = 256;
	now.config_version = 1;
	assert_int_equal(gatt_server_set_config(&s, &now), 0);
	next.id = 256;
	next.tdma_slot = 1;
	next.tdma_slot_count = 2;
	next.config_version = 2;
	config_write(&s, &next, &r);
	assert_int_equal(r.b[0], LS_ATT_WRITE_RSP);
	assert_int_equal(k.calls, 1);
	uint8_t rd[3] = {LS_ATT_READ_REQ, GATT_H_CONFIG, 0};

	r = req(&s, rd, 3);
	assert_int_equal(ls_msg_decode(r.b + 1, r.n - 1, &e), 0);
	back = e.body.beacon_config;
	assert_int_equal(back.config_version, 2);
	assert_int_equal(back.tdma_slot_count, 2);
	/* The program refuses version 3: an application error, and the value stays at 2. */
	k.verdict = -EINVAL;
	next.config_version = 3;
	config_write(&s, &next, &r);
	assert_error(&r, LS_ATT_WRITE_REQ, GATT_H_CONFIG, LS_ATT_E_CONFIG_REFUSED);
	r = req(&s, rd, 3);
	assert_int_equal(ls_msg_decode(r.b + 1, r.n - 1, &e), 0);
	assert_int_equal(e.body.beacon_config.config_version, 2);
	/* Bytes that are not an Envelope{beacon_config}: refused before the program sees them. */
	uint8_t junk[6] = {LS_ATT_WRITE_REQ, GATT_H_CONFIG, 0, 0xFF, 0xFF, 0xFF};

	r = req(&s, junk, sizeof(junk));
	assert_error(&r, LS_ATT_WRITE_REQ, GATT_H_CONFIG, LS_ATT_E_CONFIG_REFUSED);
	assert_int_equal(k.calls, 2);
	assert_int_equal(s.stats.config_writes, 1);
	assert_int_equal(s.stats.config_refused, 2);
}

static void test_every_truncation_of_every_request_is_answered_safely(void **state)
{
	(void)state;
	struct gatt_server s;
	const uint8_t ops[] = {
		LS_ATT_MTU_REQ,           LS_ATT_FIND_INFO_REQ, LS_ATT_FIND_BY_TYPE_REQ,
		LS_ATT_READ_BY_TYPE_REQ,  LS_ATT_READ_REQ,      LS_ATT_READ_BLOB_REQ,
		LS_ATT_READ_BY_GROUP_REQ, LS_ATT_WRITE_REQ,     LS_ATT_WRITE_CMD};
	uint8_t p[32];

	gatt_server_init(&s, "t");
	for (size_t i = 0; i < sizeof(ops); i++) {
		for (size_t len = 1; len <= sizeof(p); len++) {
			memset(p, 0x01, sizeof(p));
			p[0] = ops[i];
			struct rsp r = req(&s, p, len);

			/* Either an answer of its kind, an error, or (commands) nothing. */
			assert_true(r.n == 0 || r.b[0] == LS_ATT_ERROR_RSP ||
				    r.b[0] == ops[i] + 1u);
			gatt_server_connect(&s);
		}
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_mtu_is_the_smaller_of_both_and_never_below_23),
		cmocka_unit_test(test_discovery_finds_the_documented_layout),
		cmocka_unit_test(test_discovery_works_at_the_default_mtu),
		cmocka_unit_test(test_primary_services_by_group_type),
		cmocka_unit_test(test_bad_requests_get_the_specified_errors),
		cmocka_unit_test(test_long_name_reads_in_blobs),
		cmocka_unit_test(test_notifications_need_the_cccd_and_number_the_stream),
		cmocka_unit_test(test_a_message_longer_than_mtu_minus_3_is_dropped_not_split),
		cmocka_unit_test(
			test_config_reads_back_what_was_accepted_and_refusals_change_nothing),
		cmocka_unit_test(test_every_truncation_of_every_request_is_answered_safely),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
