// SPDX-License-Identifier: BSD-3-Clause
//
// "HOST:PORT" as lodestoned's and the console's options give a listener or a broker: the port
// after the last colon, IPv6 hosts in brackets ("[::1]:7700").
#pragma once

#include <stdexcept>
#include <string>

namespace lodestone::service
{

/// @throws std::runtime_error without a colon or a port after it
inline void split_host_port(const std::string &s, std::string &host, std::string &port)
{
	const auto colon = s.rfind(':');
	if (colon == std::string::npos || colon + 1 >= s.size()) {
		throw std::runtime_error("expected HOST:PORT, got '" + s + "'");
	}
	host = s.substr(0, colon);
	port = s.substr(colon + 1);
	if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
		host = host.substr(1, host.size() - 2);
	}
}

} // namespace lodestone::service
