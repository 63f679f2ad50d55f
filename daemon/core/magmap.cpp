// SPDX-License-Identifier: BSD-3-Clause
#include "core/magmap.hpp"

#include <algorithm>
#include <cmath>

#include "core/fixed.hpp"

namespace lodestone
{
namespace det = fx::det;

namespace
{

constexpr double kDeg = 3.14159265358979323846 / 180.0;

std::int32_t cell_index(double v, double cell)
{
	return static_cast<std::int32_t>(std::floor(v / cell));
}

int yaw_sector(double yaw)
{
	double u = yaw / (2 * det::kPi);
	u -= std::floor(u);
	int s = static_cast<int>(u * 8.0);
	return s < 0 ? 0 : (s > 7 ? 7 : s);
}

int popcount8(std::uint8_t v)
{
	int n = 0;
	for (; v; v &= static_cast<std::uint8_t>(v - 1)) {
		n++;
	}
	return n;
}

} // namespace

MagMap::MagMap(const Params &p) : p_(p), level_(static_cast<std::size_t>(std::max(1, p.levels)))
{
}

void MagMap::add_to(int level, std::int32_t ix, std::int32_t iy, const MagObservation &o,
		    int sector)
{
	MagCell &c = level_[static_cast<std::size_t>(level)][key(ix, iy)];
	double s = 0, co = 0;
	det::sincos(o.dir_rad, s, co);
	c.n += o.weight;
	c.c += o.weight * co;
	c.s += o.weight * s;
	c.mag += o.weight * o.magnitude_ut;
	c.mag2 += o.weight * o.magnitude_ut * o.magnitude_ut;
	c.inc += o.weight * o.inclination_rad;
	c.inc2 += o.weight * o.inclination_rad * o.inclination_rad;
	if (o.weight > 0) {
		c.sectors = static_cast<std::uint8_t>(c.sectors | (1u << sector));
		if (o.session != c.last_session) {
			c.last_session = o.session;
			c.sessions = c.sessions < 0xFFFFFFFFu ? c.sessions + 1 : c.sessions;
		}
	}
	if (c.n <= 1e-9) {
		level_[static_cast<std::size_t>(level)].erase(key(ix, iy));
	}
}

void MagMap::add(const MagObservation &o)
{
	const int sector = yaw_sector(o.device_yaw_rad);
	for (int l = 0; l < static_cast<int>(level_.size()); l++) {
		const double cell = std::ldexp(p_.cell_m, l); // exact: each level doubles
		add_to(l, cell_index(o.x, cell), cell_index(o.y, cell), o, sector);
	}
	total_ += o.weight;
	version_++;
}

void MagMap::decay(double factor)
{
	for (auto &lvl : level_) {
		for (auto it = lvl.begin(); it != lvl.end();) {
			MagCell &c = it->second;
			c.n *= factor;
			c.c *= factor;
			c.s *= factor;
			c.mag *= factor;
			c.mag2 *= factor;
			c.inc *= factor;
			c.inc2 *= factor;
			it = c.n < 1e-3 ? lvl.erase(it) : std::next(it);
		}
	}
	total_ *= factor;
	version_++;
}

bool MagMap::cell_direction(const MagCell &c, double &mean, double &sigma)
{
	if (c.n <= 0) {
		return false;
	}
	const double R = det::sqrt(c.c * c.c + c.s * c.s) / c.n;
	mean = det::atan2(c.s, c.c);
	// circular standard deviation sqrt(-2 ln R) (Mardia & Jupp 2000, §2.3.4)
	sigma = R >= 1 ? 0 : (R > 1e-12 ? det::sqrt(-2 * det::log(R)) : 3.0);
	return true;
}

bool MagMap::level_lookup(int level, double x, double y, MagLookup &out) const
{
	const auto &lvl = level_[static_cast<std::size_t>(level)];
	const double cell = p_.cell_m * static_cast<double>(1 << level);
	// Bilinear between the four cell centres around (x, y).
	const double fx_ = x / cell - 0.5, fy = y / cell - 0.5;
	const double x0 = std::floor(fx_), y0 = std::floor(fy);
	const double ax = fx_ - x0, ay = fy - y0;
	double vc = 0, vs = 0, bw = 0, var = 0, conf = 0;
	for (int j = 0; j < 4; j++) {
		const std::int32_t ix = static_cast<std::int32_t>(x0) + (j & 1);
		const std::int32_t iy = static_cast<std::int32_t>(y0) + (j >> 1);
		const double b = ((j & 1) ? ax : 1 - ax) * ((j >> 1) ? ay : 1 - ay);
		auto it = lvl.find(key(ix, iy));
		if (it == lvl.end() || it->second.n < p_.min_n || b <= 0) {
			continue;
		}
		const MagCell &c = it->second;
		double mean = 0, sigma = 0;
		if (!cell_direction(c, mean, sigma)) {
			continue;
		}
		if (popcount8(c.sectors) < 2) {
			sigma = det::sqrt(sigma * sigma + (p_.one_sector_sigma_deg * kDeg) *
								  (p_.one_sector_sigma_deg * kDeg));
		}
		double s = 0, co = 0;
		det::sincos(mean, s, co);
		vc += b * co;
		vs += b * s;
		var += b * sigma * sigma;
		conf += b * std::min(1.0, c.n / p_.full_confidence_n) *
			(popcount8(c.sectors) >= 2 ? 1.0 : 0.5);
		bw += b;
	}
	if (bw < 0.35) {
		return false;
	}
	// Disagreement between the interpolated cells widens σ (resultant length of the blend).
	const double R = det::sqrt(vc * vc + vs * vs) / bw;
	const double spread = R >= 1 ? 0 : (R > 1e-12 ? -2 * det::log(R) : 9.0);
	const double lvl_sigma = level * p_.level_sigma_deg * kDeg;
	const double floor = p_.sigma_floor_deg * kDeg;
	out.ok = true;
	out.level = level;
	out.mean_rad = det::atan2(vs, vc);
	out.sigma_rad = det::sqrt(var / bw + spread + lvl_sigma * lvl_sigma + floor * floor);
	// The level's coarser support is in σ (level_sigma and the coarse cell's own spread, which
	// holds the field's variation across it); confidence is the support: samples and headings.
	out.confidence = conf / bw * std::min(1.0, bw);
	return true;
}

MagLookup MagMap::lookup(double x, double y, double min_confidence) const
{
	MagLookup out, best;
	for (int l = 0; l < static_cast<int>(level_.size()); l++) {
		if (level_lookup(l, x, y, out)) {
			if (out.confidence >= min_confidence) {
				return out;
			}
			if (!best.ok || out.confidence > best.confidence) {
				best = out;
			}
		}
	}
	return best;
}

std::vector<MagMap::Entry> MagMap::entries() const
{
	std::vector<Entry> v;
	v.reserve(level_[0].size());
	for (const auto &[k, c] : level_[0]) {
		v.push_back({static_cast<std::int32_t>(k >> 32),
			     static_cast<std::int32_t>(static_cast<std::uint32_t>(k & 0xFFFFFFFF)),
			     c});
	}
	std::sort(v.begin(), v.end(), [](const Entry &a, const Entry &b) {
		return a.ix != b.ix ? a.ix < b.ix : a.iy < b.iy;
	});
	return v;
}

void MagMap::put(std::int32_t ix, std::int32_t iy, const MagCell &c)
{
	level_[0][key(ix, iy)] = c;
	// Coarser levels are sums of the finest cells they cover.
	for (int l = 1; l < static_cast<int>(level_.size()); l++) {
		const std::int32_t jx = ix >> l, jy = iy >> l; // floor division by 2^l
		MagCell &d = level_[static_cast<std::size_t>(l)][key(jx, jy)];
		d.n += c.n;
		d.c += c.c;
		d.s += c.s;
		d.mag += c.mag;
		d.mag2 += c.mag2;
		d.inc += c.inc;
		d.inc2 += c.inc2;
		d.sectors = static_cast<std::uint8_t>(d.sectors | c.sectors);
		d.sessions = std::max(d.sessions, c.sessions);
	}
	total_ += c.n;
}

} // namespace lodestone
