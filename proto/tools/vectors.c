/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The golden vectors. Values are realistic where a field has a physical meaning (ranges and
 * receive powers as a DWM1000 reports them, an ARKit pose, a magnetometer sample from the
 * slam3d recordings) and extreme where the encoding has an edge (maximum lengths, maximum
 * integers, negative zig-zag values, multi-byte UTF-8, empty messages, unknown fields).
 *
 * Never change an existing vector: add a new one. A changed vector means old peers and the
 * committed files disagree, which is what these vectors exist to catch.
 */
#include "vectors.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>

#include "ls_frame.h"

#define SET_BODY(env, member) ((env)->which_body = lodestone_v1_Envelope_##member##_tag)

static void copy_str(char *dst, size_t cap, const char *src)
{
	snprintf(dst, cap, "%s", src);
}

static void v_hello(ls_envelope *e)
{
	e->seq = 1;
	e->sent_us = 1520631995641905ull;
	SET_BODY(e, hello);
	lodestone_v1_Hello *m = &e->body.hello;

	m->protocol_version = lodestone_v1_ProtocolVersion_PROTOCOL_VERSION_1;
	copy_str(m->device_id, sizeof(m->device_id), "phone-1");
	/* 64 characters: the longest token */
	copy_str(m->token, sizeof(m->token),
		 "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08");
	m->capabilities = lodestone_v1_Capability_CAPABILITY_VIO |
			  lodestone_v1_Capability_CAPABILITY_MAG |
			  lodestone_v1_Capability_CAPABILITY_RANGES |
			  lodestone_v1_Capability_CAPABILITY_CONTENT |
			  lodestone_v1_Capability_CAPABILITY_POSE;
	copy_str(m->software, sizeof(m->software), "lodestone-phone/0.1.0");
}

static void v_welcome(ls_envelope *e)
{
	e->seq = 1;
	SET_BODY(e, welcome);
	lodestone_v1_Welcome *m = &e->body.welcome;

	m->protocol_version = 1;
	copy_str(m->session_id, sizeof(m->session_id), "s-000017-phone-1");
	m->map_version = 42;
	copy_str(m->server, sizeof(m->server), "lodestoned/0.1.0");
}

static void v_error_auth(ls_envelope *e)
{
	e->seq = 2;
	SET_BODY(e, error);
	e->body.error.code = lodestone_v1_ErrorCode_ERROR_AUTH;
	copy_str(e->body.error.text, sizeof(e->body.error.text), "unknown token for device \"x\"");
	e->body.error.ref_seq = 1;
}

static void v_range_typical(ls_envelope *e)
{
	e->seq = 1043;
	e->sent_us = 1520631996170101ull;
	SET_BODY(e, range);
	lodestone_v1_RangeReport *m = &e->body.range;

	m->tag_id = 1;
	m->beacon_id = 3;
	m->seq = 1042;
	m->range_mm = 2880;
	m->tag_time_us = 1520631996169449ull;
	m->has_quality = true;
	m->quality.rx_power_dbm = -79.25f;
	m->quality.fp_power_dbm = -81.5f;
	m->quality.clock_offset_ppm = -7.0f;
	m->quality.nlos = 0.125f;
	m->quality.bias_correction_mm = -23;
}

static void v_range_garbage(ls_envelope *e)
{
	/* A radio error: the tag saturates an absurd range instead of wrapping it. */
	e->seq = 1044;
	SET_BODY(e, range);
	lodestone_v1_RangeReport *m = &e->body.range;

	m->tag_id = 1;
	m->beacon_id = 4;
	m->seq = 1043;
	m->range_mm = INT32_MIN;
	m->tag_time_us = 1520631996201000ull;
}

static void v_range_negative(ls_envelope *e)
{
	e->seq = 1045;
	SET_BODY(e, range);
	lodestone_v1_RangeReport *m = &e->body.range;

	m->tag_id = 1;
	m->beacon_id = 0;
	m->seq = 1044;
	m->range_mm = -312;
	m->tag_time_us = 1520631996233000ull;
	m->has_quality = true;
	m->quality.rx_power_dbm = -93.0f;
	m->quality.fp_power_dbm = -104.75f;
	m->quality.nlos = 1.0f;
}

static void v_range_max(ls_envelope *e)
{
	e->seq = UINT32_MAX;
	e->sent_us = UINT64_MAX;
	SET_BODY(e, range);
	lodestone_v1_RangeReport *m = &e->body.range;

	m->tag_id = UINT32_MAX;
	m->beacon_id = UINT32_MAX;
	m->seq = UINT32_MAX;
	m->range_mm = INT32_MAX;
	m->tag_time_us = UINT64_MAX;
	m->has_quality = true;
	m->quality.rx_power_dbm = -3.40282347e38f;
	m->quality.fp_power_dbm = 1.17549435e-38f;
	m->quality.clock_offset_ppm = 3.40282347e38f;
	m->quality.nlos = 1.0f;
	m->quality.bias_correction_mm = INT32_MIN;
}

static void v_vio(ls_envelope *e)
{
	e->seq = 17;
	SET_BODY(e, vio);
	lodestone_v1_VioPose *m = &e->body.vio;

	copy_str(m->device_id, sizeof(m->device_id), "phone-1");
	m->time_us = 1520631995652397ull;
	m->has_position = true;
	m->position.x = 0.004544f;
	m->position.y = -0.007184f;
	m->position.z = 0.000246f;
	m->has_orientation = true;
	m->orientation.w = 0.70105738f;
	m->orientation.x = -0.05f;
	m->orientation.y = 0.03f;
	m->orientation.z = -0.70987f;
	m->tracking = lodestone_v1_TrackingState_TRACKING_NORMAL;
}

static void v_vio_limited_origin(ls_envelope *e)
{
	/* Position present but all zero: encoded as an empty submessage, not omitted. */
	e->seq = 18;
	SET_BODY(e, vio);
	lodestone_v1_VioPose *m = &e->body.vio;

	copy_str(m->device_id, sizeof(m->device_id), "phone-1");
	m->time_us = 1520631995641905ull;
	m->has_position = true;
	m->has_orientation = true;
	m->orientation.w = 1.0f;
	m->tracking = lodestone_v1_TrackingState_TRACKING_LIMITED;
}

static void v_mag_utf8(ls_envelope *e)
{
	e->seq = 19;
	SET_BODY(e, mag);
	lodestone_v1_MagSample *m = &e->body.mag;

	/* multi-byte UTF-8 in a string field */
	copy_str(m->device_id, sizeof(m->device_id), "t\xc3\xa9l\xc3\xa9phone-\xce\xbc");
	m->time_us = 1520631995675986ull;
	m->has_field_ut = true;
	m->field_ut.x = 17.154f;
	m->field_ut.y = -17.381f;
	m->field_ut.z = -25.752f;
	m->calibrated = true;
	m->accuracy = lodestone_v1_MagAccuracy_MAG_ACCURACY_HIGH;
}

static void v_pose_tracking(ls_envelope *e)
{
	e->seq = 900;
	SET_BODY(e, pose);
	lodestone_v1_PoseEstimate *m = &e->body.pose;

	copy_str(m->device_id, sizeof(m->device_id), "phone-1");
	m->time_us = 1520632001000000ull;
	m->has_translation = true;
	m->translation.x = -2.5f;
	m->translation.y = 4.75f;
	m->translation.z = 1.25f;
	m->theta = -2.35619449f;
	m->has_position = true;
	m->position.x = -3.125f;
	m->position.y = 5.0f;
	m->position.z = 1.375f;
	m->sigma_xy = 0.085f;
	m->sigma_z = 0.21f;
	m->sigma_theta = 0.0523598776f;
	m->status = lodestone_v1_PoseStatus_POSE_TRACKING;
	m->scale = 1.0205f;
	m->range_seq = 1042;
}

static void v_pose_initializing(ls_envelope *e)
{
	/* status 0 is the proto3 default: it is not on the wire at all. */
	e->seq = 1;
	SET_BODY(e, pose);
	copy_str(e->body.pose.device_id, sizeof(e->body.pose.device_id), "phone-2");
	e->body.pose.time_us = 1520631995700000ull;
	e->body.pose.status = lodestone_v1_PoseStatus_POSE_INITIALIZING;
}

static void v_content_max(ls_envelope *e)
{
	e->seq = 33;
	SET_BODY(e, content);
	lodestone_v1_ContentAnchor *m = &e->body.content;

	copy_str(m->id, sizeof(m->id), "3f2c8e0a-51b4-4d8e-9a6f-0c9d2b7e1a44");
	m->has_pose = true;
	m->pose.has_position = true;
	m->pose.position.x = 1.5f;
	m->pose.position.y = -0.25f;
	m->pose.position.z = 1.1f;
	m->pose.has_orientation = true;
	m->pose.orientation.w = 0.92387953f;
	m->pose.orientation.z = 0.38268343f;
	m->payload.size = sizeof(m->payload.bytes);
	for (size_t i = 0; i < m->payload.size; i++) {
		m->payload.bytes[i] = (uint8_t)i; /* every byte value once */
	}
	copy_str(m->owner, sizeof(m->owner), "console-0123456789abcdef01234567");
	m->version = 3;
	m->updated_us = 1520632010000000ull;
}

static void v_content_delete(ls_envelope *e)
{
	e->seq = 34;
	SET_BODY(e, content);
	lodestone_v1_ContentAnchor *m = &e->body.content;

	copy_str(m->id, sizeof(m->id), "fire-2");
	copy_str(m->owner, sizeof(m->owner), "phone-2");
	m->version = 7;
	m->deleted = true;
}

static void v_beacon_info(ls_envelope *e)
{
	e->seq = 5;
	SET_BODY(e, beacon_info);
	lodestone_v1_BeaconInfo *m = &e->body.beacon_info;

	m->id = 3;
	m->has_position = true;
	m->position.x = -4.41f;
	m->position.y = -3.225f;
	m->position.z = 2.514f;
	m->tx_antenna_delay = 16436; /* Decawave's default antenna delay, ticks */
	m->rx_antenna_delay = 16436;
	m->tdma_slot = 2;
	copy_str(m->name, sizeof(m->name), "day");
}

static void v_beacon_config(ls_envelope *e)
{
	e->seq = 6;
	SET_BODY(e, beacon_config);
	lodestone_v1_BeaconConfig *m = &e->body.beacon_config;

	m->id = 11;
	m->has_position = true;
	m->position.x = 12.0f;
	m->position.y = 30.5f;
	m->position.z = 2.6f;
	m->tx_antenna_delay = 16400;
	m->rx_antenna_delay = 16472;
	m->tdma_slot = 3;
	m->tdma_slot_count = 4;
	m->tdma_slot_us = 2500;
	m->channel = 5;
	m->config_version = 9;
}

static void v_beacon_health(ls_envelope *e)
{
	e->seq = 7;
	SET_BODY(e, beacon_health);
	lodestone_v1_BeaconHealth *m = &e->body.beacon_health;

	m->id = 11;
	m->uptime_ms = 86400000ull * 45;
	m->attempts = 4000000;
	m->successes = 3987654;
	m->timeouts = 12346;
	m->rx_errors = 211;
	m->resets = 1;
	m->temperature_c = 41.5f;
	m->voltage_v = 3.296875f;
	m->config_version = 9;
}

static void v_stats(ls_envelope *e)
{
	e->seq = 8;
	SET_BODY(e, stats);
	lodestone_v1_LinkStats *m = &e->body.stats;

	m->frames_ok = 123456789012ull;
	m->frames_bad_crc = 3;
	m->frames_oversize = 1;
	m->frames_version = 1;
	m->frames_malformed = 2;
	m->bytes_skipped = 517;
	m->messages_duplicate = 4;
	m->messages_out_of_order = 5;
	m->messages_dropped_queue = 6;
	m->messages_dropped_rate = 7;
	m->messages_lost = 8;
}

static void v_empty(ls_envelope *e)
{
	e->seq = 9; /* a keep-alive: no body */
}

static void v_unknown_fields(ls_envelope *e)
{
	v_range_typical(e);
}

/* Fields 99 (varint 150) and 100 (length-delimited "future") a newer schema might send. */
static const uint8_t unknown_future[] = {0x98, 0x06, 0x96, 0x01, 0xa2, 0x06, 0x06,
					 'f',  'u',  't',  'u',  'r',  'e'};

const struct ls_vector ls_vectors[] = {
	{"01-hello", "Hello from a phone: protocol 1, longest token, five capability bits", v_hello,
	 NULL, 0, 0},
	{"02-welcome", "Welcome answering an accepted Hello", v_welcome, NULL, 0, 0},
	{"03-error-auth", "Error ERROR_AUTH with a quoted name in the text", v_error_auth, NULL, 0,
	 0},
	{"04-range-typical", "RangeReport as a DWM1000 tag relays it, with receive quality",
	 v_range_typical, NULL, 0, 0},
	{"05-range-garbage", "RangeReport with a saturated absurd range (INT32_MIN) and no quality",
	 v_range_garbage, NULL, 0, 0},
	{"06-range-negative", "RangeReport with a negative range and full NLOS hint",
	 v_range_negative, NULL, 0, 0},
	{"07-range-max", "RangeReport with every integer at its maximum and extreme floats",
	 v_range_max, NULL, 0, 0},
	{"08-vio", "VioPose, tracking normal", v_vio, NULL, 0, 0},
	{"09-vio-limited-origin", "VioPose at the AR origin: an empty position submessage",
	 v_vio_limited_origin, NULL, 0, 0},
	{"10-mag-utf8", "MagSample, calibrated, with a multi-byte UTF-8 device id", v_mag_utf8,
	 NULL, 0, 0},
	{"11-pose-tracking", "PoseEstimate while tracking", v_pose_tracking, NULL, 0, 0},
	{"12-pose-initializing", "PoseEstimate with status 0 (absent on the wire)",
	 v_pose_initializing, NULL, 0, 0},
	{"13-content-max", "ContentAnchor with the longest id and a 256-byte payload",
	 v_content_max, NULL, 0, 0},
	{"14-content-delete", "ContentAnchor tombstone (deleted)", v_content_delete, NULL, 0, 0},
	{"15-beacon-info", "BeaconInfo with Decawave's default antenna delays", v_beacon_info, NULL,
	 0, 0},
	{"16-beacon-config", "BeaconConfig pushed over the CAN backbone", v_beacon_config, NULL, 0,
	 0},
	{"17-beacon-health", "BeaconHealth after 45 days", v_beacon_health, NULL, 0, 0},
	{"18-stats", "LinkStats with every counter set", v_stats, NULL, 0, 0},
	{"19-empty", "Envelope with a sequence number and no body (keep-alive)", v_empty, NULL, 0,
	 0},
	{"20-unknown-fields",
	 "RangeReport followed by fields 99 and 100 from a newer schema: readers skip them",
	 v_unknown_fields, unknown_future, sizeof(unknown_future), 0},
	{"21-frame-version-2",
	 "A frame whose header says protocol version 2: rejected as bad-version, answered with "
	 "ERROR_VERSION",
	 v_hello, NULL, 0, 2},
};

const size_t ls_vectors_count = sizeof(ls_vectors) / sizeof(ls_vectors[0]);

int ls_vector_frame(const struct ls_vector *v, ls_envelope *env, uint8_t *out, size_t cap,
		    size_t *len)
{
	size_t plen;

	memset(env, 0, sizeof(*env));
	v->build(env);
	*len = 0;
	if (cap < LS_FRAME_OVERHEAD) {
		return -ENOSPC;
	}
	uint8_t *payload = out + LS_FRAME_HEADER_LEN;
	size_t room = cap - LS_FRAME_OVERHEAD;
	int rc = ls_msg_encode(env, payload, room, &plen);

	if (rc < 0) {
		return rc;
	}
	if (plen + v->unknown_len > room) {
		return -ENOSPC;
	}
	if (v->unknown_len > 0) {
		memcpy(payload + plen, v->unknown, v->unknown_len);
		plen += v->unknown_len;
	}
	rc = ls_frame_encode(payload, plen, out, cap);
	if (rc < 0) {
		return rc;
	}
	if (v->frame_version != 0 && v->frame_version != LS_FRAME_VERSION) {
		/* Same payload and CRC; only the header changes. */
		rc = ls_frame_write_header(v->frame_version, plen, out, cap);
		if (rc < 0) {
			return rc;
		}
	}
	*len = plen + LS_FRAME_OVERHEAD;
	return 0;
}
