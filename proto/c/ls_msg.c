/* SPDX-License-Identifier: BSD-3-Clause */
#include "ls_msg.h"

#include <errno.h>
#include <string.h>

#include <pb_decode.h>
#include <pb_encode.h>

#include "ls_frame.h"

_Static_assert(lodestone_v1_Envelope_size <= LS_FRAME_MAX_PAYLOAD,
	       "the largest Envelope must fit one frame");

int ls_msg_encode(const ls_envelope *env, uint8_t *out, size_t cap, size_t *len)
{
	size_t need;

	*len = 0;
	if (!pb_get_encoded_size(&need, lodestone_v1_Envelope_fields, env)) {
		return -EINVAL;
	}
	if (need > cap) {
		return -ENOSPC;
	}
	pb_ostream_t os = pb_ostream_from_buffer(out, cap);

	if (!pb_encode(&os, lodestone_v1_Envelope_fields, env)) {
		return -EINVAL;
	}
	*len = os.bytes_written;
	return 0;
}

int ls_msg_decode(const uint8_t *in, size_t len, ls_envelope *env)
{
	pb_istream_t is = pb_istream_from_buffer(in, len);

	memset(env, 0, sizeof(*env));
	if (!pb_decode(&is, lodestone_v1_Envelope_fields, env)) {
		memset(env, 0, sizeof(*env));
		return -EBADMSG;
	}
	return 0;
}

int ls_msg_frame(const ls_envelope *env, uint8_t *out, size_t cap, size_t *len)
{
	size_t plen;

	*len = 0;
	if (cap < LS_FRAME_OVERHEAD) {
		return -ENOSPC;
	}
	/* Encode in place after the header, then write header and CRC around it. */
	int rc = ls_msg_encode(env, out + LS_FRAME_HEADER_LEN, cap - LS_FRAME_OVERHEAD, &plen);

	if (rc < 0) {
		return rc;
	}
	rc = ls_frame_encode(out + LS_FRAME_HEADER_LEN, plen, out, cap);
	if (rc < 0) {
		return rc;
	}
	*len = (size_t)rc;
	return 0;
}

const char *ls_msg_body_name(pb_size_t which_body)
{
	switch (which_body) {
	case 0:
		return "none";
	case lodestone_v1_Envelope_vio_tag:
		return "vio";
	case lodestone_v1_Envelope_mag_tag:
		return "mag";
	case lodestone_v1_Envelope_range_tag:
		return "range";
	case lodestone_v1_Envelope_pose_tag:
		return "pose";
	case lodestone_v1_Envelope_hello_tag:
		return "hello";
	case lodestone_v1_Envelope_welcome_tag:
		return "welcome";
	case lodestone_v1_Envelope_error_tag:
		return "error";
	case lodestone_v1_Envelope_stats_tag:
		return "stats";
	case lodestone_v1_Envelope_content_tag:
		return "content";
	case lodestone_v1_Envelope_beacon_info_tag:
		return "beacon_info";
	case lodestone_v1_Envelope_beacon_config_tag:
		return "beacon_config";
	case lodestone_v1_Envelope_beacon_health_tag:
		return "beacon_health";
	default:
		return "unknown";
	}
}
