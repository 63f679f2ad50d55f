// SPDX-License-Identifier: BSD-3-Clause
#include "io/error.hpp"

#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>

namespace lodestone::io
{

namespace
{

// 10^k for k in [0, 22]: all exactly representable in double.
constexpr double kPow10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
			     1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

// Clinger's fast path ("How to read floating point numbers accurately", PLDI 1990): a decimal
// with at most 15-16 significant digits (mantissa below 2^53) and a power of ten within 10^22
// converts with one correctly rounded multiply or divide of two exact doubles — the same
// result strtod gives. Everything else goes to strtod.
bool fast_double(const char *p, const char *end, double &out)
{
	bool neg = false;
	if (p < end && (*p == '-' || *p == '+')) {
		neg = *p == '-';
		p++;
	}
	std::uint64_t mant = 0;
	int digits = 0, frac = 0;
	bool any = false, dot = false;
	for (; p < end; p++) {
		if (*p >= '0' && *p <= '9') {
			any = true;
			if (mant == 0 && *p == '0') {
				frac += dot;
				continue; // leading zeros carry no precision
			}
			if (++digits > 18) {
				return false;
			}
			mant = mant * 10 + static_cast<std::uint64_t>(*p - '0');
			frac += dot;
		} else if (*p == '.' && !dot) {
			dot = true;
		} else {
			return false; // exponents, junk: the slow path decides
		}
	}
	if (!any || mant >= (1ull << 53) || frac > 22) {
		return false;
	}
	const double v = static_cast<double>(mant) / kPow10[frac];
	out = neg ? -v : v;
	return true;
}

} // namespace

bool parse_double(std::string_view s, double &out)
{
	if (s.empty()) {
		return false;
	}
	if (fast_double(s.data(), s.data() + s.size(), out)) {
		return true;
	}
	const std::string z(s); // strtod needs a terminator
	char *end = nullptr;
	errno = 0;
	const double v = std::strtod(z.c_str(), &end);
	// the whole field: a NUL inside it would stop strtod early and hide what follows
	if (end == z.c_str() || end != z.c_str() + z.size() || errno == ERANGE ||
	    !std::isfinite(v)) {
		return false;
	}
	out = v;
	return true;
}

bool parse_uint(std::string_view s, unsigned long long &out)
{
	if (s.empty() || s.size() > 19) {
		return false;
	}
	unsigned long long v = 0;
	for (char c : s) {
		if (c < '0' || c > '9') {
			return false;
		}
		v = v * 10 + static_cast<unsigned long long>(c - '0');
	}
	out = v;
	return true;
}

void split_csv(std::string_view line, std::vector<std::string_view> &fields)
{
	fields.clear();
	std::size_t start = 0, end = line.size();
	if (end > 0 && line[end - 1] == '\r') {
		end--;
	}
	for (std::size_t i = 0; i <= end; i++) {
		if (i == end || line[i] == ',') {
			fields.push_back(line.substr(start, i - start));
			start = i + 1;
		}
	}
}

} // namespace lodestone::io
