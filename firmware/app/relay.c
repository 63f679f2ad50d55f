/* SPDX-License-Identifier: BSD-3-Clause */
#include "relay.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>

void relay_make_hello(ls_envelope *env, uint32_t tag_id, uint64_t now_us)
{
	memset(env, 0, sizeof(*env));
	env->sent_us = now_us;
	env->which_body = lodestone_v1_Envelope_hello_tag;
	env->body.hello.protocol_version = lodestone_v1_ProtocolVersion_PROTOCOL_VERSION_1;
	snprintf(env->body.hello.device_id, sizeof(env->body.hello.device_id), "tag-%u",
		 (unsigned)tag_id);
	env->body.hello.capabilities = lodestone_v1_Capability_CAPABILITY_RANGES;
	snprintf(env->body.hello.software, sizeof(env->body.hello.software), "%s", RELAY_SOFTWARE);
}

void relay_make_range(ls_envelope *env, const lodestone_v1_RangeReport *rep, uint64_t now_us)
{
	memset(env, 0, sizeof(*env));
	env->sent_us = now_us;
	env->which_body = lodestone_v1_Envelope_range_tag;
	env->body.range = *rep;
}

int relay_kind_of(const char *spec)
{
	if (strcmp(spec, "none") == 0) {
		return RELAY_NONE;
	}
	if ((strncmp(spec, "unix:", 5) == 0 && spec[5] != '\0') || strncmp(spec, "tcp:", 4) == 0) {
		return RELAY_SOCKET;
	}
	if (strncmp(spec, "hid:", 4) == 0 && spec[4] != '\0') {
		return RELAY_HID;
	}
	if (strncmp(spec, "ble:", 4) == 0) {
		const char *d = spec + 4;

		if (strncmp(d, "hci", 3) == 0) {
			d += 3;
		}
		if (*d == '\0' || strspn(d, "0123456789") != strlen(d) || strlen(d) > 3) {
			return -EINVAL;
		}
		return RELAY_BLE;
	}
	return -EINVAL;
}
