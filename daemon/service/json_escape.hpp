// SPDX-License-Identifier: BSD-3-Clause
//
// A string's JSON escaping (RFC 8259 §7), for the small JSON payloads lodestoned and the web
// console write by hand: quote, backslash and control characters escaped, the rest as it is.
#pragma once

#include <cstdio>
#include <string>
#include <string_view>

namespace lodestone::service
{

/// @p s's characters as they go between a JSON string's quotes.
inline std::string json_escape(std::string_view s)
{
	std::string o;
	for (char ch : s) {
		const auto c = static_cast<unsigned char>(ch);
		if (ch == '"' || ch == '\\') {
			o += '\\';
			o += ch;
		} else if (c < 0x20) {
			char b[8];
			std::snprintf(b, sizeof(b), "\\u%04x", c);
			o += b;
		} else {
			o += ch;
		}
	}
	return o;
}

} // namespace lodestone::service
