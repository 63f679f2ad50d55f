// SPDX-License-Identifier: BSD-3-Clause
//
// An Envelope's body as the proto3 JSON that lodestoned publishes on MQTT (PREFIX/content/ID,
// PREFIX/beacon/ID/health, ...) and the web console answers an edit with: ls_msg_to_json of the
// envelope, the envelope's own braces and body name taken off.
#pragma once

#include <cstddef>
#include <string>

#include "ls_msg.h"

namespace lodestone::service
{

/// The body of @p env as one line of proto3 JSON: ls_msg_to_json gives {"pose":{...}}, and the
/// topic names the type, so the payload is the inner object ("{}" if it does not fit 4 KiB).
inline std::string body_json(const ls_envelope &env)
{
	static thread_local char buf[4096];
	const int n = ls_msg_to_json(&env, buf, sizeof(buf));
	if (n < 0) {
		return "{}";
	}
	std::string s(buf, static_cast<std::size_t>(n));
	const auto colon = s.find(':');
	if (s.size() < 4 || colon == std::string::npos || s.back() != '}') {
		return s;
	}
	return s.substr(colon + 1, s.size() - colon - 2);
}

} // namespace lodestone::service
