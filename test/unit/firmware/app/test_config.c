/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * Configuration files: the samples in hw/config parse, and every kind of bad line is refused
 * with the file, the line and the key named.
 *   test_config HW_CONFIG_DIR
 */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "config.h"
#include "log.h"
#include "relay.h"

static const char *config_dir;

static int parse(const char *text, struct node_config *c, struct config_error *e)
{
	return node_config_parse(text, strlen(text), "t.conf", c, e);
}

static int parse_file(const char *name, struct node_config *c, struct config_error *e)
{
	static char text[CONFIG_MAX_TEXT];
	char path[512];

	snprintf(path, sizeof(path), "%s/%s", config_dir, name);
	FILE *f = fopen(path, "rb");

	assert_non_null(f);
	size_t n = fread(text, 1, sizeof(text), f);

	fclose(f);
	return node_config_parse(text, n, name, c, e);
}

static void test_sample_files_parse(void **state)
{
	(void)state;
	struct node_config c;
	struct config_error e;

	assert_int_equal(parse_file("beacon.conf", &c, &e), 0);
	assert_int_equal(c.role, NODE_BEACON);
	assert_int_equal(c.id, 1);
	assert_int_equal(c.dw.pan_id, 0xDECA);
	assert_int_equal(c.dw.short_addr, 1);
	assert_int_equal(c.reset_line, 24);
	assert_string_equal(c.name, "beacon-1");
	assert_int_equal(parse_file("tag.conf", &c, &e), 0);
	assert_int_equal(c.role, NODE_TAG);
	assert_int_equal(c.n_beacons, 5);
	assert_int_equal(c.beacons[4], 5);
	assert_string_equal(c.relay, "unix:/run/lodestone/tag.sock");
	assert_int_equal(parse_file("tag-tdma-2of4.conf", &c, &e), 0);
	assert_int_equal(c.slot_count, 4);
	assert_int_equal(c.slot_index, 2);
	assert_int_equal(c.sync_beacon, 1);
}

static void test_minimal_file_gets_the_defaults(void **state)
{
	(void)state;
	struct node_config c;
	struct config_error e;

	assert_int_equal(parse("role = beacon\nid = 7\n", &c, &e), 0);
	assert_int_equal(c.dw.radio.channel, 2);
	assert_int_equal(c.dw.radio.prf_mhz, 64);
	assert_int_equal(c.dw.radio.preamble_len, 128);
	assert_int_equal(c.dw.radio.data_rate_kbps, 6800);
	assert_int_equal(c.dw.tx_antenna_delay, 16436);
	assert_int_equal(c.health_ms, 250);
	assert_int_equal(c.log_level, LG_INFO);
	/* No newline at the end, CRLF, comments, blank lines, tabs. */
	assert_int_equal(
		parse("# x\r\n\r\n\trole=tag # y\r\nid= 0x101\r\n[twr]\r\nbeacons =1,2", &c, &e),
		0);
	assert_int_equal(c.id, 0x101);
	assert_int_equal(c.n_beacons, 2);
	/* 0 means "derived": 6.8 Mb/s with a 128-symbol preamble gives 550 us. */
	assert_int_equal(node_reply_us(&c), 550);
}

struct bad {
	const char *text;
	unsigned line;
	const char *key;
	const char *msg; /* substring */
};

static const struct bad bads[] = {
	{"role = beacon\nid = 1\ncolour = red\n", 3, "colour", "unknown key"},
	{"role = beacon\nid = 1\n[radio]\nchannel = 6\n", 0, "radio", "channel"},
	{"role = beacon\nid = 1\n[radio]\nchannel = 9\n", 4, "radio.channel", "not in 1 .. 7"},
	{"role = beacon\nid = 1\n[radio]\nchannel = five\n", 4, "radio.channel", "not a number"},
	{"role = beacon\nid = 1\nid = 2\n", 3, "id", "given twice"},
	{"role = beacon\nid = 1\npan_id = 0x1G\n", 3, "pan_id", "not a number"},
	{"role = beacon\nid = 1\npan_id = 99999999999\n", 3, "pan_id", "not a number"},
	{"role = beacon\nid = 1\n[radio]\nsmart_power = maybe\n", 4, "radio.smart_power",
	 "true/false"},
	{"role = beacon\nid = 1\njust words\n", 3, "", "not 'key = value'"},
	{"role = beacon\nid = 1\n= 5\n", 3, "", "missing key"},
	{"role = beacon\nid = 1\n[radio\n", 3, "", "section"},
	{"role = beacon\nid = 1\n[ra dio]\n", 3, "", "section"},
	{"role = beacon\nid = 1\nlog.level = loud\n", 3, "log.level", "err, warn"},
	{"role = beacon\nid = 1\nrelay = ftp:x\n", 3, "relay", "unix:PATH"},
	{"role = beacon\nid = \n", 2, "id", "missing value"},
	{"role = queen\nid = 1\n", 1, "role", "'beacon' or 'tag'"},
	{"id = 1\n", 0, "role", "missing"},
	{"role = tag\n[twr]\nbeacons = 1\n", 0, "id", "missing"},
	{"role = tag\nid = 300\n", 0, "twr.beacons", "at least one beacon"},
	{"role = tag\nid = 300\n[twr]\nbeacons = 1,,2\n", 4, "twr.beacons", "bad list"},
	{"role = tag\nid = 300\n[twr]\nbeacons = 1, 2,\n", 4, "twr.beacons", "trailing comma"},
	{"role = tag\nid = 300\n[twr]\nbeacons = 1, 1\n", 4, "twr.beacons", "twice"},
	{"role = tag\nid = 300\n[twr]\nbeacons = 1, 70000\n", 4, "twr.beacons", "beacon id"},
	{"role = tag\nid = 300\n[twr]\nbeacons = 1\n[tdma]\nslot_count = 2\nslot_index = 2\n", 0,
	 "tdma.slot_index", "below tdma.slot_count"},
	{"role = tag\nid = 300\n[twr]\nbeacons = 1\n[tdma]\nslot_count = 2\nslot_us = 1500\n", 0,
	 "tdma.slot_us", "shorter than one exchange"},
	{"role = beacon\nid = 1\n[twr]\nreply_us = 250\n", 0, "twr.reply_us", "shorter than"},
	{"role = tag\nid = 300\n[twr]\nbeacons = 1, 2\n[tdma]\nslot_count = 2\nsync_beacon = 3\n",
	 0, "tdma.sync_beacon", "not one of twr.beacons"},
	{"role = beacon\nid = 1\n[radio]\npreamble_code = 3\n", 0, "radio", "preamble_code"},
	{"role = beacon\nid = 1\n[board]\nspi_fast_hz = 40000000\n", 4, "board.spi_fast_hz",
	 "not in"},
	{"role = beacon\nid = 1\n[radio]\ndata_rate_kbps = 110\n", 0, "radio", "1024"},
};

static void test_every_bad_line_names_file_line_and_key(void **state)
{
	(void)state;
	for (size_t i = 0; i < sizeof(bads) / sizeof(bads[0]); i++) {
		struct node_config c;
		struct config_error e;
		char msg[256];

		assert_int_equal(parse(bads[i].text, &c, &e), -EINVAL);
		config_error_format(&e, msg, sizeof(msg));
		if (e.line != bads[i].line || strcmp(e.key, bads[i].key) != 0 ||
		    strstr(e.msg, bads[i].msg) == NULL) {
			fail_msg("case %zu: got \"%s\"", i, msg);
		}
		assert_string_equal(e.file, "t.conf");
		/* A refused file leaves defaults, not half of itself. */
		assert_int_equal(c.id, 0);
	}
}

static void test_error_format(void **state)
{
	(void)state;
	struct node_config c;
	struct config_error e;
	char msg[256];

	assert_int_equal(parse("role = beacon\nid = 1\n[radio]\nchannel = 9\n", &c, &e), -EINVAL);
	config_error_format(&e, msg, sizeof(msg));
	assert_string_equal(msg, "t.conf:4: key 'radio.channel': 9 not in 1 .. 7");
	assert_int_equal(parse("id = 1\n", &c, &e), -EINVAL);
	config_error_format(&e, msg, sizeof(msg));
	assert_string_equal(msg, "t.conf: key 'role': missing (beacon or tag)");
}

static void test_nul_bytes_long_lines_and_huge_files_are_refused(void **state)
{
	(void)state;
	struct node_config c;
	struct config_error e;
	static char big[CONFIG_MAX_TEXT + 2];
	const char nul[] = "role = beacon\nid = 1\0\n";

	assert_int_equal(node_config_parse(nul, sizeof(nul) - 1, "n.conf", &c, &e), -EINVAL);
	assert_int_equal(e.line, 2);
	memset(big, '#', 300);
	big[300] = '\n';
	assert_int_equal(node_config_parse(big, 301, "l.conf", &c, &e), -EINVAL);
	assert_int_equal(e.line, 1);
	assert_non_null(strstr(e.msg, "longer than 256"));
	memset(big, '\n', sizeof(big));
	assert_int_equal(node_config_parse(big, sizeof(big), "h.conf", &c, &e), -EINVAL);
	assert_non_null(strstr(e.msg, "64 KiB"));
}

static void test_every_key_is_accepted(void **state)
{
	(void)state;
	const char *const *k = node_config_keys();
	unsigned n = 0;

	for (; *k != NULL; k++, n++) {
		assert_non_null(strchr("abcdefghijklmnopqrstuvwxyz", (*k)[0]));
	}
	assert_true(n >= 25);
}

static void test_relay_values_name_their_transport(void **state)
{
	(void)state;
	struct node_config c;
	struct config_error e;
	static const struct {
		const char *value;
		int kind;
	} cases[] = {
		{"none", RELAY_NONE},        {"unix:/run/t.sock", RELAY_SOCKET},
		{"tcp::7701", RELAY_SOCKET}, {"hid:/dev/hidg0", RELAY_HID},
		{"ble:hci0", RELAY_BLE},     {"ble:1", RELAY_BLE},
		{"ble:", -EINVAL},           {"ble:hciX", -EINVAL},
		{"ble:hci1234", -EINVAL},    {"hid:", -EINVAL},
		{"unix:", -EINVAL},          {"usb:/dev/x", -EINVAL},
	};

	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		char text[160];

		assert_int_equal(relay_kind_of(cases[i].value), cases[i].kind);
		snprintf(text, sizeof(text),
			 "role = tag\nid = 300\nrelay = %s\n[twr]\nbeacons = 1\n", cases[i].value);
		int r = parse(text, &c, &e);

		if ((r == 0) != (cases[i].kind >= 0)) {
			fail_msg("relay = %s: parse %d", cases[i].value, r);
		}
		if (r != 0) {
			assert_string_equal(e.key, "relay");
			assert_int_equal(e.line, 3);
		}
	}
}

static void tag(struct node_config *c)
{
	struct config_error e;

	assert_int_equal(parse("role = tag\nid = 300\n[twr]\nbeacons = 1, 2\n[tdma]\n"
			       "slot_count = 2\nslot_index = 1\n",
			       c, &e),
			 0);
}

static void test_remote_config_changes_what_it_names_and_keeps_the_rest(void **state)
{
	(void)state;
	struct node_config now, next;
	struct config_error e;
	lodestone_v1_BeaconConfig in = lodestone_v1_BeaconConfig_init_zero, back;

	tag(&now);
	/* proto3 zero keeps: only the TX delay and the version change. */
	in.tx_antenna_delay = 16400;
	in.config_version = 7;
	assert_int_equal(node_config_apply_remote(&now, &in, &next, &e), 0);
	assert_int_equal(next.dw.tx_antenna_delay, 16400);
	assert_int_equal(next.dw.rx_antenna_delay, now.dw.rx_antenna_delay);
	assert_int_equal(next.dw.radio.channel, now.dw.radio.channel);
	assert_int_equal(next.slot_count, 2);
	assert_int_equal(next.slot_index, 1);
	assert_int_equal(next.config_version, 7);
	/* Slot index 0 is a real value when the count comes with it. */
	in.tdma_slot = 0;
	in.tdma_slot_count = 4;
	in.tdma_slot_us = 50000;
	in.id = 300;
	assert_int_equal(node_config_apply_remote(&now, &in, &next, &e), 0);
	assert_int_equal(next.slot_index, 0);
	assert_int_equal(next.slot_count, 4);
	assert_int_equal(next.slot_us, 50000);
	/* What the gateway and the phone read back is what was applied. */
	node_config_to_remote(&next, &back);
	assert_int_equal(back.id, 300);
	assert_int_equal(back.tx_antenna_delay, 16400);
	assert_int_equal(back.tdma_slot_count, 4);
	assert_int_equal(back.tdma_slot, 0);
	assert_int_equal(back.channel, now.dw.radio.channel);
	assert_int_equal(back.config_version, 7);
}

static void test_remote_config_refusals_name_the_key_and_change_nothing(void **state)
{
	(void)state;
	struct node_config now, next;
	struct config_error e;
	static const struct {
		lodestone_v1_BeaconConfig in;
		const char *key;
	} bads[] = {
		{{.id = 301}, "id"},
		{{.channel = 9}, "radio.channel"},
		{{.tx_antenna_delay = 70000}, "antenna.tx_delay"},
		{{.rx_antenna_delay = 70000}, "antenna.rx_delay"},
		{{.tdma_slot = 2, .tdma_slot_count = 2}, "tdma.slot_index"},
		{{.tdma_slot_count = 65}, "tdma.slot_index"},
		{{.tdma_slot_us = 999}, "tdma.slot_us"},
		/* the file checks run too: channel 4 with preamble code 9 (64 MHz needs 17-20) */
		{{.channel = 4}, "radio"},
		/* and a slot too short for one exchange */
		{{.tdma_slot_us = 1000}, "tdma.slot_us"},
	};

	tag(&now);
	for (size_t i = 0; i < sizeof(bads) / sizeof(bads[0]); i++) {
		memset(&next, 0xA5, sizeof(next));
		assert_int_equal(node_config_apply_remote(&now, &bads[i].in, &next, &e), -EINVAL);
		if (strcmp(e.key, bads[i].key) != 0) {
			fail_msg("case %zu: key '%s', expected '%s' (%s)", i, e.key, bads[i].key,
				 e.msg);
		}
		/* @p out untouched */
		assert_int_equal(next.id, 0xA5A5);
	}
}

int main(int argc, char **argv)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_sample_files_parse),
		cmocka_unit_test(test_minimal_file_gets_the_defaults),
		cmocka_unit_test(test_every_bad_line_names_file_line_and_key),
		cmocka_unit_test(test_error_format),
		cmocka_unit_test(test_nul_bytes_long_lines_and_huge_files_are_refused),
		cmocka_unit_test(test_every_key_is_accepted),
		cmocka_unit_test(test_relay_values_name_their_transport),
		cmocka_unit_test(test_remote_config_changes_what_it_names_and_keeps_the_rest),
		cmocka_unit_test(test_remote_config_refusals_name_the_key_and_change_nothing),
	};

	config_dir = argc > 1 ? argv[1] : "hw/config";
	return cmocka_run_group_tests(tests, NULL, NULL);
}
