// SPDX-License-Identifier: BSD-3-Clause
#include "io/error.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace lodestone::io {

bool parse_double(const std::string &s, double &out)
{
	if (s.empty()) {
		return false;
	}
	char *end = nullptr;
	errno = 0;
	const double v = std::strtod(s.c_str(), &end);
	if (end == s.c_str() || *end != '\0' || errno == ERANGE || !std::isfinite(v)) {
		return false;
	}
	out = v;
	return true;
}

bool parse_uint(const std::string &s, unsigned long long &out)
{
	if (s.empty() || s[0] == '-' || s[0] == '+') {
		return false;
	}
	char *end = nullptr;
	errno = 0;
	const unsigned long long v = std::strtoull(s.c_str(), &end, 10);
	if (*end != '\0' || errno == ERANGE) {
		return false;
	}
	out = v;
	return true;
}

void split_csv(const std::string &line, std::vector<std::string> &fields)
{
	fields.clear();
	std::size_t start = 0, end = line.size();
	if (end > 0 && line[end - 1] == '\r') {
		end--;
	}
	for (std::size_t i = 0; i <= end; i++) {
		if (i == end || line[i] == ',') {
			fields.emplace_back(line, start, i - start);
			start = i + 1;
		}
	}
}

} // namespace lodestone::io
