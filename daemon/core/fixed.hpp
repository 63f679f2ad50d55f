// SPDX-License-Identifier: BSD-3-Clause
//
// Integer arithmetic for the production particle filter: Q formats, binary angles, and the
// table-driven sin/cos and Gaussian it uses instead of libm (distances never need a square
// root per particle: see the squared-distance likelihood table in particle_filter.hpp). Everything here is exact
// integer code or IEEE basic double operations (+ - * / and sqrt, correctly rounded on every
// platform), so results are bit-identical on x86-64 and on the Pi Zero's ARM1176 — libm's
// transcendental functions differ between glibc and musl in the last bit, and never appear on
// the fixed-point path.
#pragma once

#include <array>
#include <bit>
#include <cstdint>
#include <cstdlib>

#include "core/ensure.hpp"

namespace lodestone::fx
{

// ---- Q formats ------------------------------------------------------------------------------

/// Position coordinate [m] in Q16.16: 1/65,536 m (15 µm) resolution, ±32.7 km range.
using q16_16 = std::int32_t;
inline constexpr int kPosFrac = 16;
inline constexpr double kPosOne = 65536.0;

/// VIO scale s in unsigned Q1.15: 32,768 = 1.0, range [0, 2).
using uq1_15 = std::uint16_t;
inline constexpr int kScaleFrac = 15;
inline constexpr std::uint32_t kScaleOne = 1u << kScaleFrac;

/// Binary angle: the full circle is 2^16, so wrap-around is free (unsigned overflow).
using bam16 = std::uint16_t;
inline constexpr double kBamPerRad = 65536.0 / 6.283185307179586476925286766559;

/// Signed difference a - b of two binary angles, in (-2^15, 2^15].
constexpr std::int16_t bam_diff(bam16 a, bam16 b)
{
	return static_cast<std::int16_t>(static_cast<std::uint16_t>(a - b));
}

/// Round a double to the nearest integer, halves away from zero (exact, no libm).
constexpr std::int64_t round_to_i64(double v)
{
	// v + 0.5 is exact for |v| < 2^52, so truncation is the intended rounding here; std::lround
	// is not constexpr (the tables are built at compile time).
	// NOLINTNEXTLINE(bugprone-incorrect-roundings)
	return v >= 0 ? static_cast<std::int64_t>(v + 0.5) : -static_cast<std::int64_t>(-v + 0.5);
}

constexpr q16_16 to_q16(double metres)
{
	return static_cast<q16_16>(round_to_i64(metres * kPosOne));
}

constexpr double from_q16(std::int64_t q)
{
	return static_cast<double>(q) / kPosOne;
}

/// Radians (any value) to a binary angle.
constexpr bam16 to_bam(double rad)
{
	const std::int64_t b = round_to_i64(rad * kBamPerRad);
	return static_cast<bam16>(static_cast<std::uint64_t>(b) & 0xFFFFu);
}

/// Binary angle to radians in [-pi, pi).
constexpr double from_bam(bam16 a)
{
	return static_cast<double>(static_cast<std::int16_t>(a)) / kBamPerRad;
}

// ---- deterministic double math (table construction, input conversion) ----------------------

namespace det
{

inline constexpr double kPi = 3.141592653589793238462643383279502884;

/// @p a into (-pi, pi], with basic operations only (the same result on every platform).
constexpr double wrap_pi(double a)
{
	while (a > kPi) {
		a -= 2 * kPi;
	}
	while (a <= -kPi) {
		a += 2 * kPi;
	}
	return a;
}

/// sin(x) for |x| <= pi/4 by Taylor series to x^19 (error < 1e-17).
constexpr double sin_small(double x)
{
	double x2 = x * x, term = x, sum = x;
	for (int k = 1; k <= 9; k++) {
		term *= -x2 / static_cast<double>((2 * k) * (2 * k + 1));
		sum += term;
	}
	return sum;
}

constexpr double cos_small(double x)
{
	double x2 = x * x, term = 1.0, sum = 1.0;
	for (int k = 1; k <= 9; k++) {
		term *= -x2 / static_cast<double>((2 * k - 1) * (2 * k));
		sum += term;
	}
	return sum;
}

/// sin and cos of any x: reduce to an octant, then the series (only + - * /).
constexpr void sincos(double x, double &s, double &c)
{
	const double half_pi = kPi / 2;
	double q = x / half_pi;
	std::int64_t n = round_to_i64(q);
	double r = (x - static_cast<double>(n) * half_pi);
	double sr = sin_small(r), cr = cos_small(r);
	switch (static_cast<int>(((n % 4) + 4) % 4)) {
	case 0:
		s = sr, c = cr;
		break;
	case 1:
		s = cr, c = -sr;
		break;
	case 2:
		s = -sr, c = -cr;
		break;
	default:
		s = -cr, c = sr;
		break;
	}
}

/// exp(x) by range reduction x = k ln2 + r and a Taylor series in r.
constexpr double exp(double x)
{
	if (x < -745.0) {
		return 0.0;
	}
	const double ln2 = 0.693147180559945309417232121458176568;
	std::int64_t k = round_to_i64(x / ln2);
	double r = x - static_cast<double>(k) * ln2;
	double term = 1.0, sum = 1.0;
	for (int i = 1; i <= 20; i++) {
		term *= r / i;
		sum += term;
	}
	// times 2^k, in exact power-of-two steps of at most 2^±512 (bit_cast builds them)
	while (k != 0) {
		const std::int64_t s = k > 512 ? 512 : (k < -512 ? -512 : k);
		sum *= std::bit_cast<double>(static_cast<std::uint64_t>(1023 + s) << 52);
		k -= s;
	}
	return sum;
}

/// Natural logarithm: x = m 2^k with m in [sqrt(1/2), sqrt 2), then 2 atanh((m-1)/(m+1)).
constexpr double log(double x)
{
	if (x <= 0) {
		return -1e308;
	}
	int k = 0;
	while (x > 1.4142135623730951) {
		x *= 0.5;
		k++;
	}
	while (x < 0.7071067811865476) {
		x *= 2.0;
		k--;
	}
	const double t = (x - 1) / (x + 1), t2 = t * t;
	double term = t, sum = t;
	for (int i = 1; i <= 30; i++) {
		term *= t2;
		sum += term / (2 * i + 1);
	}
	return 2 * sum + k * 0.693147180559945309417232121458176568;
}

/// Square root by Newton's method (IEEE sqrt would do; this keeps it constexpr).
constexpr double sqrt(double x)
{
	if (x <= 0) {
		return 0;
	}
	double g = x > 1 ? x : 1;
	for (int i = 0; i < 200; i++) {
		double n = 0.5 * (g + x / g);
		if (n == g) {
			break;
		}
		g = n;
	}
	return g;
}

/// atan2(y, x) in (-pi, pi]: octant reduction and the series of atan on [0, tan(pi/8)].
constexpr double atan2(double y, double x)
{
	if (x == 0 && y == 0) {
		return 0;
	}
	double ax = x < 0 ? -x : x, ay = y < 0 ? -y : y;
	bool swap = ay > ax;
	double t = swap ? ax / ay : ay / ax; // in [0, 1]
	// atan(t) = pi/8 + atan((t - tan(pi/8)) / (1 + t tan(pi/8))) brings t below 0.415
	const double tan8 = 0.414213562373095048801688724209698079;
	double base = 0;
	if (t > tan8) {
		t = (t - tan8) / (1 + t * tan8);
		base = kPi / 8;
	}
	// |t| <= tan(pi/8): t^45 / 45 < 1e-19, so 22 terms reach full double precision
	double t2 = t * t, term = t, sum = t;
	for (int k = 1; k <= 22; k++) {
		term *= -t2;
		sum += term / (2 * k + 1);
	}
	double a = base + sum;
	if (swap) {
		a = kPi / 2 - a;
	}
	if (x < 0) {
		a = kPi - a;
	}
	return y < 0 ? -a : a;
}

} // namespace det

// ---- tables ---------------------------------------------------------------------------------

/// sin/cos: 4,096 entries per circle (0.088° steps), Q1.14, indexed by bam16 >> 4.
inline constexpr int kTrigBits = 12;
inline constexpr int kTrigOne = 1 << 14;

/// Gaussian by inverse CDF: 4,096 quantiles of N(0,1) at (i + 0.5) / 4096, in Q4.12.
inline constexpr int kGaussBits = 12;
inline constexpr int kGaussOne = 1 << 12;

struct Tables {
	std::array<std::int16_t, 1 << kTrigBits> sin;
	std::array<std::int16_t, 1 << kGaussBits> gauss;
};

/// The immutable tables, computed at compile time (constinit) with the deterministic
/// arithmetic above: the same bytes on every platform, and no initialization at run time.
extern const Tables kTables;

/// For code that wants a reference (tests).
inline const Tables &tables()
{
	return kTables;
}

/// sin of a binary angle, Q1.14.
inline std::int32_t sin_q14(bam16 a)
{
	return kTables.sin[a >> (16 - kTrigBits)];
}

/// cos of a binary angle, Q1.14.
inline std::int32_t cos_q14(bam16 a)
{
	return kTables.sin[static_cast<bam16>(a + 0x4000u) >> (16 - kTrigBits)];
}

/// Particle positions [m] in Q21.10: 1/1,024 m (~1 mm) resolution, ±2,097 km range.
using q21_10 = std::int32_t;
inline constexpr double kQ10One = 1024.0;

constexpr q21_10 to_q10(double metres)
{
	return static_cast<q21_10>(round_to_i64(metres * kQ10One));
}

/// Integer atan2 for the fixed-point path: deterministic, returns a binary angle.
bam16 atan2_bam(double y, double x);

} // namespace lodestone::fx
