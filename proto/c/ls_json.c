/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * Envelope -> proto3 JSON (https://protobuf.dev/programming-guides/proto3/#json): what the golden
 * vectors' descriptions, `lodestone-proto dump` and the MQTT bridge print. Field names are the
 * .proto names; fields holding their default value are omitted, as the canonical mapping does.
 */
#include <errno.h>
#include <float.h>
#include <inttypes.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ls_msg.h"

struct jw {
	char *out;
	size_t cap;
	size_t len;
	bool overflow;
	bool first; /* no member written yet in the current object */
};

static void jw_raw(struct jw *w, const char *s, size_t n)
{
	if (w->overflow || w->len + n + 1 > w->cap) {
		w->overflow = true;
		return;
	}
	memcpy(w->out + w->len, s, n);
	w->len += n;
	w->out[w->len] = '\0';
}

static void jw_puts(struct jw *w, const char *s)
{
	jw_raw(w, s, strlen(s));
}

/* Append what snprintf() wrote into @p tmp (its return value @p n), or flag overflow. */
static void jw_num(struct jw *w, const char *tmp, size_t cap, int n)
{
	if (n < 0 || (size_t)n >= cap) {
		w->overflow = true;
		return;
	}
	jw_raw(w, tmp, (size_t)n);
}

#define JW_FMT(w, ...)                                                   \
	do {                                                             \
		char jw_tmp_[48];                                        \
		jw_num((w), jw_tmp_, sizeof(jw_tmp_),                    \
		       snprintf(jw_tmp_, sizeof(jw_tmp_), __VA_ARGS__)); \
	} while (0)

static void jw_key(struct jw *w, const char *key)
{
	if (!w->first) {
		jw_puts(w, ",");
	}
	w->first = false;
	jw_puts(w, "\"");
	jw_puts(w, key);
	jw_puts(w, "\":");
}

static void jw_open(struct jw *w, const char *key)
{
	if (key) {
		jw_key(w, key);
	}
	jw_puts(w, "{");
	w->first = true;
}

static void jw_close(struct jw *w)
{
	jw_puts(w, "}");
	w->first = false;
}

static void jw_string_value(struct jw *w, const char *s, size_t n)
{
	jw_puts(w, "\"");
	for (size_t i = 0; i < n; i++) {
		unsigned char c = (unsigned char)s[i];

		if (c == '"' || c == '\\') {
			char esc[2] = {'\\', (char)c};

			jw_raw(w, esc, 2);
		} else if (c < 0x20) {
			JW_FMT(w, "\\u%04x", c);
		} else {
			jw_raw(w, (const char *)&c, 1);
		}
	}
	jw_puts(w, "\"");
}

static void jw_u32(struct jw *w, const char *key, uint32_t v)
{
	if (v != 0) {
		jw_key(w, key);
		JW_FMT(w, "%" PRIu32, v);
	}
}

static void jw_i32(struct jw *w, const char *key, int32_t v)
{
	if (v != 0) {
		jw_key(w, key);
		JW_FMT(w, "%" PRId32, v);
	}
}

static void jw_u64(struct jw *w, const char *key, uint64_t v)
{
	if (v != 0) {
		jw_key(w, key);
		JW_FMT(w, "\"%" PRIu64 "\"", v);
	}
}

static void jw_bool(struct jw *w, const char *key, bool v)
{
	if (v) {
		jw_key(w, key);
		jw_puts(w, "true");
	}
}

/*
 * The shortest decimal (6 to 9 significant digits; 9 always round-trips a float32) that reads
 * back as the same float and, read as a double, stays within +-FLT_MAX: readers such as Python's
 * json_format reject "-3.40282347e+38" as out of range although it rounds to -FLT_MAX. Failing
 * both, the exact double value of the float.
 */
static void jw_float(struct jw *w, const char *key, float v)
{
	char tmp[40];

	if (v == 0.0f && !signbit(v)) {
		return;
	}
	jw_key(w, key);
	if (isnan(v)) {
		jw_puts(w, "\"NaN\"");
		return;
	}
	if (isinf(v)) {
		jw_puts(w, v > 0 ? "\"Infinity\"" : "\"-Infinity\"");
		return;
	}
	for (int prec = 6; prec <= 9; prec++) {
		snprintf(tmp, sizeof(tmp), "%.*g", prec, (double)v);
		double back = strtod(tmp, NULL);

		if ((float)back == v && fabs(back) <= (double)FLT_MAX) {
			jw_puts(w, tmp);
			return;
		}
	}
	JW_FMT(w, "%.17g", (double)v);
}

static void jw_str(struct jw *w, const char *key, const char *s)
{
	if (s[0] != '\0') {
		jw_key(w, key);
		jw_string_value(w, s, strlen(s));
	}
}

static void jw_bytes(struct jw *w, const char *key, const uint8_t *b, size_t n)
{
	static const char b64[] =
		"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

	if (n == 0) {
		return;
	}
	jw_key(w, key);
	jw_puts(w, "\"");
	for (size_t i = 0; i < n; i += 3) {
		uint32_t v = (uint32_t)b[i] << 16;
		size_t rem = n - i;

		if (rem > 1) {
			v |= (uint32_t)b[i + 1] << 8;
		}
		if (rem > 2) {
			v |= b[i + 2];
		}
		char q[4] = {b64[(v >> 18) & 63], b64[(v >> 12) & 63], '=', '='};

		if (rem > 1) {
			q[2] = b64[(v >> 6) & 63];
		}
		if (rem > 2) {
			q[3] = b64[v & 63];
		}

		jw_raw(w, q, 4);
	}
	jw_puts(w, "\"");
}

/* Enums print by name; a value this schema does not know prints as its number (proto3 rule). */
static void jw_enum(struct jw *w, const char *key, int v, const char *name)
{
	if (v == 0) {
		return;
	}
	jw_key(w, key);
	if (strcmp(name, "unknown") == 0) {
		JW_FMT(w, "%d", v);
	} else {
		jw_string_value(w, name, strlen(name));
	}
}

static void jw_vec3(struct jw *w, const char *key, bool has, const lodestone_v1_Vec3 *v)
{
	if (!has) {
		return;
	}
	jw_open(w, key);
	jw_float(w, "x", v->x);
	jw_float(w, "y", v->y);
	jw_float(w, "z", v->z);
	jw_close(w);
}

static void jw_quat(struct jw *w, const char *key, bool has, const lodestone_v1_Quat *q)
{
	if (!has) {
		return;
	}
	jw_open(w, key);
	jw_float(w, "w", q->w);
	jw_float(w, "x", q->x);
	jw_float(w, "y", q->y);
	jw_float(w, "z", q->z);
	jw_close(w);
}

static void body_hello(struct jw *w, const lodestone_v1_Hello *m)
{
	jw_u32(w, "protocol_version", m->protocol_version);
	jw_str(w, "device_id", m->device_id);
	jw_str(w, "token", m->token);
	jw_u32(w, "capabilities", m->capabilities);
	jw_str(w, "software", m->software);
}

static void body_welcome(struct jw *w, const lodestone_v1_Welcome *m)
{
	jw_u32(w, "protocol_version", m->protocol_version);
	jw_str(w, "session_id", m->session_id);
	jw_u32(w, "map_version", m->map_version);
	jw_str(w, "server", m->server);
}

static void body_error(struct jw *w, const lodestone_v1_Error *m)
{
	jw_enum(w, "code", (int)m->code, lodestone_v1_ErrorCode_name(m->code));
	jw_str(w, "text", m->text);
	jw_u32(w, "ref_seq", m->ref_seq);
}

static void body_range(struct jw *w, const lodestone_v1_RangeReport *m)
{
	jw_u32(w, "tag_id", m->tag_id);
	jw_u32(w, "beacon_id", m->beacon_id);
	jw_u32(w, "seq", m->seq);
	jw_i32(w, "range_mm", m->range_mm);
	jw_u64(w, "tag_time_us", m->tag_time_us);
	if (m->has_quality) {
		const lodestone_v1_RangeQuality *q = &m->quality;

		jw_open(w, "quality");
		jw_float(w, "rx_power_dbm", q->rx_power_dbm);
		jw_float(w, "fp_power_dbm", q->fp_power_dbm);
		jw_float(w, "clock_offset_ppm", q->clock_offset_ppm);
		jw_float(w, "nlos", q->nlos);
		jw_i32(w, "bias_correction_mm", q->bias_correction_mm);
		jw_close(w);
	}
}

static void body_vio(struct jw *w, const lodestone_v1_VioPose *m)
{
	jw_str(w, "device_id", m->device_id);
	jw_u64(w, "time_us", m->time_us);
	jw_vec3(w, "position", m->has_position, &m->position);
	jw_quat(w, "orientation", m->has_orientation, &m->orientation);
	jw_enum(w, "tracking", (int)m->tracking, lodestone_v1_TrackingState_name(m->tracking));
}

static void body_mag(struct jw *w, const lodestone_v1_MagSample *m)
{
	jw_str(w, "device_id", m->device_id);
	jw_u64(w, "time_us", m->time_us);
	jw_vec3(w, "field_ut", m->has_field_ut, &m->field_ut);
	jw_bool(w, "calibrated", m->calibrated);
	jw_enum(w, "accuracy", (int)m->accuracy, lodestone_v1_MagAccuracy_name(m->accuracy));
}

static void body_pose(struct jw *w, const lodestone_v1_PoseEstimate *m)
{
	jw_str(w, "device_id", m->device_id);
	jw_u64(w, "time_us", m->time_us);
	jw_vec3(w, "translation", m->has_translation, &m->translation);
	jw_float(w, "theta", m->theta);
	jw_vec3(w, "position", m->has_position, &m->position);
	jw_float(w, "sigma_xy", m->sigma_xy);
	jw_float(w, "sigma_z", m->sigma_z);
	jw_float(w, "sigma_theta", m->sigma_theta);
	jw_enum(w, "status", (int)m->status, lodestone_v1_PoseStatus_name(m->status));
	jw_float(w, "scale", m->scale);
	jw_u32(w, "range_seq", m->range_seq);
	jw_u32(w, "input_seq", m->input_seq);
}

static void body_content(struct jw *w, const lodestone_v1_ContentAnchor *m)
{
	jw_str(w, "id", m->id);
	if (m->has_pose) {
		jw_open(w, "pose");
		jw_vec3(w, "position", m->pose.has_position, &m->pose.position);
		jw_quat(w, "orientation", m->pose.has_orientation, &m->pose.orientation);
		jw_close(w);
	}
	jw_bytes(w, "payload", m->payload.bytes, m->payload.size);
	jw_str(w, "owner", m->owner);
	jw_u32(w, "version", m->version);
	jw_bool(w, "deleted", m->deleted);
	jw_u64(w, "updated_us", m->updated_us);
}

static void body_beacon_info(struct jw *w, const lodestone_v1_BeaconInfo *m)
{
	jw_u32(w, "id", m->id);
	jw_vec3(w, "position", m->has_position, &m->position);
	jw_u32(w, "tx_antenna_delay", m->tx_antenna_delay);
	jw_u32(w, "rx_antenna_delay", m->rx_antenna_delay);
	jw_u32(w, "tdma_slot", m->tdma_slot);
	jw_str(w, "name", m->name);
}

static void body_beacon_config(struct jw *w, const lodestone_v1_BeaconConfig *m)
{
	jw_u32(w, "id", m->id);
	jw_vec3(w, "position", m->has_position, &m->position);
	jw_u32(w, "tx_antenna_delay", m->tx_antenna_delay);
	jw_u32(w, "rx_antenna_delay", m->rx_antenna_delay);
	jw_u32(w, "tdma_slot", m->tdma_slot);
	jw_u32(w, "tdma_slot_count", m->tdma_slot_count);
	jw_u32(w, "tdma_slot_us", m->tdma_slot_us);
	jw_u32(w, "channel", m->channel);
	jw_u32(w, "config_version", m->config_version);
}

static void body_beacon_health(struct jw *w, const lodestone_v1_BeaconHealth *m)
{
	jw_u32(w, "id", m->id);
	jw_u64(w, "uptime_ms", m->uptime_ms);
	jw_u32(w, "attempts", m->attempts);
	jw_u32(w, "successes", m->successes);
	jw_u32(w, "timeouts", m->timeouts);
	jw_u32(w, "rx_errors", m->rx_errors);
	jw_u32(w, "resets", m->resets);
	jw_float(w, "temperature_c", m->temperature_c);
	jw_float(w, "voltage_v", m->voltage_v);
	jw_u32(w, "config_version", m->config_version);
}

static void body_stats(struct jw *w, const lodestone_v1_LinkStats *m)
{
	jw_u64(w, "frames_ok", m->frames_ok);
	jw_u64(w, "frames_bad_crc", m->frames_bad_crc);
	jw_u64(w, "frames_oversize", m->frames_oversize);
	jw_u64(w, "frames_version", m->frames_version);
	jw_u64(w, "frames_malformed", m->frames_malformed);
	jw_u64(w, "bytes_skipped", m->bytes_skipped);
	jw_u64(w, "messages_duplicate", m->messages_duplicate);
	jw_u64(w, "messages_out_of_order", m->messages_out_of_order);
	jw_u64(w, "messages_dropped_queue", m->messages_dropped_queue);
	jw_u64(w, "messages_dropped_rate", m->messages_dropped_rate);
	jw_u64(w, "messages_lost", m->messages_lost);
	jw_u64(w, "frames_truncated", m->frames_truncated);
	jw_u64(w, "messages_unsupported", m->messages_unsupported);
}

int ls_msg_to_json(const ls_envelope *env, char *out, size_t cap)
{
	struct jw w = {.out = out, .cap = cap};

	if (cap == 0) {
		return -ENOSPC;
	}
	out[0] = '\0';
	jw_open(&w, NULL);
	jw_u32(&w, "seq", env->seq);
	jw_u64(&w, "sent_us", env->sent_us);
	if (env->which_body != 0) {
		jw_open(&w, ls_msg_body_name(env->which_body));
		switch (env->which_body) {
		case lodestone_v1_Envelope_vio_tag:
			body_vio(&w, &env->body.vio);
			break;
		case lodestone_v1_Envelope_mag_tag:
			body_mag(&w, &env->body.mag);
			break;
		case lodestone_v1_Envelope_range_tag:
			body_range(&w, &env->body.range);
			break;
		case lodestone_v1_Envelope_pose_tag:
			body_pose(&w, &env->body.pose);
			break;
		case lodestone_v1_Envelope_hello_tag:
			body_hello(&w, &env->body.hello);
			break;
		case lodestone_v1_Envelope_welcome_tag:
			body_welcome(&w, &env->body.welcome);
			break;
		case lodestone_v1_Envelope_error_tag:
			body_error(&w, &env->body.error);
			break;
		case lodestone_v1_Envelope_stats_tag:
			body_stats(&w, &env->body.stats);
			break;
		case lodestone_v1_Envelope_content_tag:
			body_content(&w, &env->body.content);
			break;
		case lodestone_v1_Envelope_beacon_info_tag:
			body_beacon_info(&w, &env->body.beacon_info);
			break;
		case lodestone_v1_Envelope_beacon_config_tag:
			body_beacon_config(&w, &env->body.beacon_config);
			break;
		case lodestone_v1_Envelope_beacon_health_tag:
			body_beacon_health(&w, &env->body.beacon_health);
			break;
		default:
			break;
		}
		jw_close(&w);
	}
	jw_close(&w);
	return w.overflow ? -ENOSPC : (int)w.len;
}
