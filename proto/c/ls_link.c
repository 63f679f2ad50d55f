/* SPDX-License-Identifier: BSD-3-Clause */
#include "ls_link.h"

#include <errno.h>
#include <string.h>

/* 6e4c000N-7a1d-4c8e-9b3f-4c4f44455354 ("...LODEST"), little-endian as on the air. */
#define LS_UUID_LE(n)                                                                              \
	{                                                                                          \
		0x54, 0x53, 0x45, 0x44, 0x4f, 0x4c, 0x3f, 0x9b, 0x8e, 0x4c, 0x1d, 0x7a, (n), 0x00, \
			0x4c, 0x6e                                                                 \
	}

const uint8_t ls_gatt_service_uuid[16] = LS_UUID_LE(0x01);
const uint8_t ls_gatt_range_uuid[16] = LS_UUID_LE(0x02);
const uint8_t ls_gatt_config_uuid[16] = LS_UUID_LE(0x03);
const uint8_t ls_gatt_stats_uuid[16] = LS_UUID_LE(0x04);

static int hid_put(const ls_envelope *env, uint8_t report[LS_HID_REPORT_LEN])
{
	size_t n = 0;
	int ret = ls_msg_encode(env, report + 1, LS_HID_MAX_ENVELOPE, &n);

	if (ret == -ENOSPC) {
		return -EMSGSIZE;
	}
	if (ret != 0) {
		return ret;
	}
	report[0] = (uint8_t)n;
	return 0;
}

int ls_hid_encode(const ls_envelope *env, uint8_t report[LS_HID_REPORT_LEN], bool *stripped)
{
	int ret;

	memset(report, 0, LS_HID_REPORT_LEN);
	if (stripped != NULL) {
		*stripped = false;
	}
	ret = hid_put(env, report);
	if (ret != -EMSGSIZE || env->which_body != lodestone_v1_Envelope_range_tag ||
	    !env->body.range.has_quality) {
		return ret;
	}
	/* PROTOCOL.md: drop the diagnostic quality fields first. */
	ls_envelope lean = *env;

	lean.body.range.has_quality = false;
	memset(&lean.body.range.quality, 0, sizeof(lean.body.range.quality));
	memset(report, 0, LS_HID_REPORT_LEN);
	ret = hid_put(&lean, report);
	if (ret == 0 && stripped != NULL) {
		*stripped = true;
	}
	return ret;
}

int ls_hid_decode(const uint8_t *report, size_t len, ls_envelope *env)
{
	memset(env, 0, sizeof(*env));
	if (len < LS_HID_REPORT_LEN) {
		return LS_HID_SHORT;
	}
	if (len > LS_HID_REPORT_LEN) {
		return LS_HID_OVERSIZE;
	}
	if (report[0] == 0 || report[0] > LS_HID_MAX_ENVELOPE) {
		return LS_HID_BAD_LENGTH;
	}
	if (ls_msg_decode(report + 1, report[0], env) != 0) {
		return LS_HID_MALFORMED;
	}
	return 0;
}

const char *ls_hid_error_name(int code)
{
	switch (code) {
	case 0:
		return "ok";
	case LS_HID_SHORT:
		return "short";
	case LS_HID_OVERSIZE:
		return "oversize";
	case LS_HID_BAD_LENGTH:
		return "bad-length";
	case LS_HID_MALFORMED:
		return "malformed";
	default:
		return "unknown";
	}
}

void ls_seq_restart(struct ls_seq *s)
{
	s->started = false;
	s->last = 0;
}

int ls_seq_check(struct ls_seq *s, uint32_t seq)
{
	if (seq == 0) {
		s->unnumbered++;
		return LS_SEQ_UNNUMBERED;
	}
	if (!s->started) {
		s->started = true;
		s->last = seq;
		s->accepted++;
		return LS_SEQ_OK;
	}
	if (seq == s->last) {
		s->duplicate++;
		return LS_SEQ_DUPLICATE;
	}
	if (seq < s->last) {
		s->out_of_order++;
		return LS_SEQ_OUT_OF_ORDER;
	}
	s->lost += (uint64_t)(seq - s->last - 1u);
	s->last = seq;
	s->accepted++;
	return LS_SEQ_OK;
}
