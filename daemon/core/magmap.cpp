// SPDX-License-Identifier: BSD-3-Clause
#include "core/magmap.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <tuple>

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

double MagMap::spread(double x, double y, double r, double min_confidence, double at_rad) const
{
	if (!(r > 0)) {
		return 0;
	}
	const double dx[4] = {r, -r, 0, 0}, dy[4] = {0, 0, r, -r};
	double ss = 0;
	int n = 0;
	for (int k = 0; k < 4; k++) {
		const MagLookup l = lookup(x + dx[k], y + dy[k], min_confidence);
		if (!l.ok || l.confidence < min_confidence) {
			continue;
		}
		const double d = det::wrap_pi(l.mean_rad - at_rad);
		ss += d * d;
		n++;
	}
	return n > 0 ? det::sqrt(ss / n) : 0;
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

double platform_bias_d2(const double a[3], const double b[3]) noexcept
{
	double d2 = 0;
	for (int k = 0; k < 3; k++) {
		d2 += (a[k] - b[k]) * (a[k] - b[k]);
	}
	return d2;
}

const DeviceCalibration *MagMap::find_calibration(const double platform_bias[3], double max_ut,
						  const std::string &device) const noexcept
{
	// pass 0: the device's own (or any, without a device); pass 1: those of no device
	for (int pass = 0; pass < 2; pass++) {
		const DeviceCalibration *best = nullptr;
		double best_d2 = max_ut * max_ut;
		for (const auto &c : calibrations_) {
			const bool eligible =
				pass == 0 ? device.empty() || c.device == device : c.device.empty();
			const double d2 = platform_bias_d2(c.platform_bias, platform_bias);
			if (eligible && d2 <= best_d2) {
				best_d2 = d2;
				best = &c;
			}
		}
		if (best || device.empty()) {
			return best;
		}
	}
	return nullptr;
}

std::size_t MagMap::mean_calibration(const std::string &device, double b[3]) const noexcept
{
	double sum[3] = {0, 0, 0}, w = 0;
	std::size_t n = 0;
	for (const auto &c : calibrations_) {
		if (!device.empty() && c.device != device) {
			continue;
		}
		// a calibration of unknown weight (an old file's 0) counts as one observation
		const double cw = c.observations > 1 ? c.observations : 1.0;
		for (int k = 0; k < 3; k++) {
			sum[k] += cw * c.hard_iron[k];
		}
		w += cw;
		n++;
	}
	if (n == 0) {
		return 0;
	}
	for (int k = 0; k < 3; k++) {
		b[k] = sum[k] / w;
	}
	return n;
}

namespace
{

using M3 = std::array<std::array<double, 3>, 3>;

// F_DEV -> F_BEAC: the attitude q (F_DEV -> F_AR), then θ about the vertical.
bool obs_rotation(const MagObservation &o, M3 &r)
{
	const double w = o.q[0], x = o.q[1], y = o.q[2], z = o.q[3];
	const double n = w * w + x * x + y * y + z * z;
	if (!(n > 0.25)) {
		return false; // not kept
	}
	const M3 a = {{{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
		       {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
		       {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}}};
	double st = 0, ct = 0;
	det::sincos(o.theta, st, ct);
	for (int j = 0; j < 3; j++) {
		r[0][j] = ct * a[0][j] - st * a[1][j];
		r[1][j] = st * a[0][j] + ct * a[1][j];
		r[2][j] = a[2][j];
	}
	return true;
}

void mul(const M3 &r, const double v[3], double out[3])
{
	for (int i = 0; i < 3; i++) {
		out[i] = r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2];
	}
}

// Eigenvalues of a symmetric 3×3 matrix by cyclic Jacobi rotations, ascending.
std::array<double, 3> sym_eigenvalues(M3 a)
{
	for (int sweep = 0; sweep < 30; sweep++) {
		const double off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
		if (!(off > 1e-24 * (a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2]))) {
			break;
		}
		for (int p = 0; p < 2; p++) {
			for (int q = p + 1; q < 3; q++) {
				if (a[p][q] == 0) {
					continue;
				}
				const double th = (a[q][q] - a[p][p]) / (2 * a[p][q]);
				const double t = (th >= 0 ? 1.0 : -1.0) /
						 (std::fabs(th) + det::sqrt(th * th + 1));
				const double c = 1 / det::sqrt(t * t + 1), s = t * c;
				for (int k = 0; k < 3; k++) { // A <- A J
					const double akp = a[k][p], akq = a[k][q];
					a[k][p] = c * akp - s * akq;
					a[k][q] = s * akp + c * akq;
				}
				for (int k = 0; k < 3; k++) { // A <- J^T A
					const double apk = a[p][k], aqk = a[q][k];
					a[p][k] = c * apk - s * aqk;
					a[q][k] = s * apk + c * aqk;
				}
			}
		}
	}
	std::array<double, 3> e = {a[0][0], a[1][1], a[2][2]};
	std::sort(e.begin(), e.end());
	return e;
}

// Solve the symmetric positive-definite N b = g (Cholesky).
bool solve3(const M3 &n, const double g[3], double b[3])
{
	M3 l{};
	for (int i = 0; i < 3; i++) {
		for (int j = 0; j <= i; j++) {
			double v = n[i][j];
			for (int k = 0; k < j; k++) {
				v -= l[i][k] * l[j][k];
			}
			if (i == j) {
				if (!(v > 0)) {
					return false;
				}
				l[i][i] = det::sqrt(v);
			} else {
				l[i][j] = v / l[j][j];
			}
		}
	}
	double y[3];
	for (int i = 0; i < 3; i++) {
		double v = g[i];
		for (int k = 0; k < i; k++) {
			v -= l[i][k] * y[k];
		}
		y[i] = v / l[i][i];
	}
	for (int i = 2; i >= 0; i--) {
		double v = y[i];
		for (int k = i + 1; k < 3; k++) {
			v -= l[k][i] * b[k];
		}
		b[i] = v / l[i][i];
	}
	return true;
}

} // namespace

HardIronFit fit_hard_iron(const std::vector<MagObservation> &obs, double cell_m, double ridge,
			  double huber_ut)
{
	HardIronFit fit;
	struct Sample {
		M3 r;
		double a[3]; // R m
		std::size_t group;
		double w = 1;
	};
	std::vector<Sample> v;
	v.reserve(obs.size());
	std::map<std::tuple<std::uint32_t, std::int32_t, std::int32_t>, std::size_t> groups;
	for (const auto &o : obs) {
		Sample s{};
		if (!obs_rotation(o, s.r)) {
			continue;
		}
		mul(s.r, o.dev, s.a);
		const auto key = std::make_tuple(o.session, cell_index(o.x, cell_m),
						 cell_index(o.y, cell_m));
		s.group = groups.emplace(key, groups.size()).first->second;
		v.push_back(s);
	}
	if (v.empty()) {
		return fit;
	}
	struct Group {
		M3 r{};
		double a[3] = {0, 0, 0};
		double w = 0;
		double turn = 0; // trace of Σ w (R_i − R̄)ᵀ(R_i − R̄)
	};
	std::vector<Group> g(groups.size());
	double b[3] = {0, 0, 0};
	// |(R_i m_i − ā_c) − (R_i − R̄_c) b|
	const auto residual = [&](const Sample &s) {
		const Group &c = g[s.group];
		double e2 = 0;
		for (int i = 0; i < 3; i++) {
			double r = s.a[i] - c.a[i];
			for (int j = 0; j < 3; j++) {
				r -= (s.r[i][j] - c.r[i][j]) * b[j];
			}
			e2 += r * r;
		}
		return det::sqrt(e2);
	};
	M3 n{};
	for (int iter = 0; iter < 6; iter++) {
		// the cells' weighted means, R̄_c and ā_c
		for (auto &c : g) {
			c = Group{};
		}
		for (const auto &s : v) {
			Group &c = g[s.group];
			c.w += s.w;
			for (int i = 0; i < 3; i++) {
				c.a[i] += s.w * s.a[i];
				for (int j = 0; j < 3; j++) {
					c.r[i][j] += s.w * s.r[i][j];
				}
			}
		}
		for (auto &c : g) {
			for (int i = 0; i < 3; i++) {
				c.a[i] /= c.w;
				for (int j = 0; j < 3; j++) {
					c.r[i][j] /= c.w;
				}
			}
		}
		n = M3{};
		double rhs[3] = {0, 0, 0};
		for (int i = 0; i < 3; i++) {
			n[i][i] = ridge;
		}
		for (const auto &s : v) {
			Group &c = g[s.group];
			M3 d;
			double y[3];
			for (int i = 0; i < 3; i++) {
				y[i] = s.a[i] - c.a[i];
				for (int j = 0; j < 3; j++) {
					d[i][j] = s.r[i][j] - c.r[i][j];
				}
			}
			for (int i = 0; i < 3; i++) {
				for (int j = 0; j < 3; j++) {
					double dd = 0;
					for (int k = 0; k < 3; k++) {
						dd += d[k][i] * d[k][j];
					}
					n[i][j] += s.w * dd;
					if (i == j) {
						c.turn += s.w * dd;
					}
				}
				double dy = 0;
				for (int k = 0; k < 3; k++) {
					dy += d[k][i] * y[k];
				}
				rhs[i] += s.w * dy;
			}
		}
		double nb[3] = {0, 0, 0};
		if (!solve3(n, rhs, nb)) {
			return fit;
		}
		double before = 0, after = 0;
		if (iter == 0) {
			for (const auto &s : v) {
				const double e = residual(s); // b = 0 still
				before += e * e;
			}
			fit.rms_before = det::sqrt(before / static_cast<double>(v.size()));
		}
		b[0] = nb[0], b[1] = nb[1], b[2] = nb[2];
		for (auto &s : v) { // Huber weights for the next round
			const double e = residual(s);
			after += e * e;
			s.w = e > huber_ut ? huber_ut / e : 1.0;
		}
		fit.rms_after = det::sqrt(after / static_cast<double>(v.size()));
	}
	for (int i = 0; i < 3; i++) {
		fit.b[i] = b[i];
		n[i][i] -= ridge;
	}
	const auto e = sym_eigenvalues(n);
	fit.info[0] = e[0], fit.info[1] = e[1], fit.info[2] = e[2];
	std::vector<std::size_t> per(g.size(), 0);
	for (const auto &s : v) {
		per[s.group]++;
	}
	for (std::size_t k = 0; k < g.size(); k++) {
		// a cell constrains b when its attitudes differ: mean |R_i − R̄|² over 0.05 (~9°)
		if (per[k] >= 2 && g[k].turn / g[k].w > 0.05) {
			fit.cells++;
			fit.observations += per[k];
		}
	}
	return fit;
}

MagObservation remove_hard_iron(const MagObservation &o, const double b[3])
{
	M3 r;
	if (!obs_rotation(o, r)) {
		return o;
	}
	MagObservation c = o;
	for (int i = 0; i < 3; i++) {
		c.dev[i] = o.dev[i] - b[i];
	}
	// the field in F_BEAC (r includes θ), then its direction and inclination as the estimator
	// computes them
	double f[3];
	mul(r, c.dev, f);
	const double h = det::sqrt(f[0] * f[0] + f[1] * f[1]);
	c.magnitude_ut = det::sqrt(c.dev[0] * c.dev[0] + c.dev[1] * c.dev[1] + c.dev[2] * c.dev[2]);
	c.inclination_rad = det::atan2(-f[2], h);
	c.dir_rad = det::atan2(f[1], f[0]);
	return c;
}

} // namespace lodestone
