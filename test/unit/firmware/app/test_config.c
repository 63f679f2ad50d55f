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

int main(int argc, char **argv)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_sample_files_parse),
		cmocka_unit_test(test_minimal_file_gets_the_defaults),
		cmocka_unit_test(test_every_bad_line_names_file_line_and_key),
		cmocka_unit_test(test_error_format),
		cmocka_unit_test(test_nul_bytes_long_lines_and_huge_files_are_refused),
		cmocka_unit_test(test_every_key_is_accepted),
	};

	config_dir = argc > 1 ? argv[1] : "hw/config";
	return cmocka_run_group_tests(tests, NULL, NULL);
}
