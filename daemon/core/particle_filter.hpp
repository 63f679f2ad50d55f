// SPDX-License-Identifier: BSD-3-Clause
//
// The particle filter of paper §IV over the state (x, y, z, θ, s): position in F_BEAC, the yaw
// θ_AR→BEAC and the VIO scale s. One implementation, templated on its arithmetic (Sophus
// style): FixedTraits is production — integer positions, integer weights whose sums are exact,
// tables instead of libm, no per-particle divide — and DoubleTraits is the reference that
// evaluates the model equations (models.hpp) directly. Both consume the same random stream, so
// on the same seed they differ only by arithmetic.
//
// θ and s are stored together as one complex number q = s e^{iθ} = a + ib: the AR→BEAC
// similarity of Eq. 1 with the VIO scale. The motion update Δ_BEAC = s R(θ) Δ_AR is then the
// complex product q Δ_AR — four multiplies, no trigonometry, no table — and a heading is read
// back as atan2(b, a) only when someone asks. In fixed point a and b are Q1.14 int16, so a
// particle is x, y, z (3 × int32), a, b (2 × int16), w (uint32): 20 bytes.
//
// Process noise (paper §III: heading drift N(0, δt σθ²), distance N(0.98 δd, (0.05 δd)²)) is
// applied per epoch, not per range: its variance accumulates while ranges arrive and is drawn
// once, at each resampling (and at least once a second). Between two draws the motion is
// deterministic, which changes nothing at the draws (variances add) and takes the random number
// generator out of the hot loop. It also means a particle's position is its position at the
// start of the epoch plus q times the VIO displacement since: the range pass computes positions
// on the fly and stores nothing but weights.
//
// Pure core: no I/O, no clock, no allocation after construction; every input carries its own
// time. noexcept throughout.
#pragma once

#include <cmath>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "core/ensure.hpp"
#include "core/fixed.hpp"
#include "core/models.hpp"
#include "core/rng.hpp"

namespace lodestone::pf
{

/// Motion since the previous update, from VIO (paper §III): a displacement in F_AR.
struct Motion {
	double dx = 0, dy = 0, dz = 0; ///< [m] in F_AR, z up
	double dt = 0;                 ///< [s]
	double extra_theta_sigma = 0;  ///< [rad] added heading diffusion (unreliable VIO)
};

/// Tunables of the per-particle models (the estimator's config holds these and more).
struct ProcessModel {
	double distance_sigma = 0.03;      ///< distance noise, fraction of the distance (§III)
	double heading_sigma_rad = 0.0087; ///< σθ: heading drift [rad/√s] (§III: N(0, δt σθ²))
	double scale_min = 0.80, scale_max = 1.25;
	/// VIO's vertical drift as a share of the distance noise: z gets N(0, (k σ_d δd)²) per
	/// epoch, drawn for resampled copies. Without it z has no process noise at all and, where
	/// the beacons are coplanar, freezes wherever initialization left it.
	double height_share = 1.0;
	/// Process noise is drawn at the first resampling once this much time has accumulated
	/// (and at least every second by diffuse()) [s].
	double noise_interval_s = 0.5;
};

/// A particle as doubles (tests, initialization, output). z is absolute (F_BEAC).
struct ParticleD {
	double x, y, z, theta, s;
};

/// Weighted statistics of the cloud.
struct CloudStats {
	double w_sum = 0;              ///< sum of weights (the arithmetic's own units)
	double ess = 0;                ///< effective sample size (Σw)² / Σw²
	double mx = 0, my = 0, mz = 0; ///< mean position [m]
	double qa = 1, qb = 0;         ///< E[s cos θ], E[s sin θ]: the mean similarity
	double vx = 0, vy = 0, vz = 0; ///< variances [m²] (spread statistics)
	double s_mean = 1, s_var = 0;  ///< (spread statistics)
	double theta_r = 0;            ///< mean resultant length of θ alone (spread statistics)

	double theta() const
	{
		return fx::det::atan2(qb, qa);
	}
	/// Mean resultant length of θ (0: uniform, 1: a single heading), from the same particles
	/// and the same moment as the other spread statistics. (|E[s e^iθ]| / E[s] would mix the
	/// means' sample with the spread's and the moment of the last update with that of the
	/// last refresh: a scale mean off by 0.5% reads as 5.7° of spread, one too high as none.)
	double resultant() const
	{
		return theta_r > 1 ? 1 : (theta_r < 0 ? 0 : theta_r);
	}
	/// Circular standard deviation of θ, sqrt(−2 ln R) (Mardia & Jupp 2000, §2.3.4) [rad].
	double theta_sigma() const
	{
		const double R = resultant();
		return R >= 1 ? 0 : (R > 1e-9 ? fx::det::sqrt(-2 * fx::det::log(R)) : fx::det::kPi);
	}
};

/// Process noise accumulated since the last draw.
struct Diffusion {
	double dt = 0;              ///< [s]
	double ax = 0, ay = 0;      ///< VIO displacement in F_AR [m]
	double extra_theta_var = 0; ///< [rad²]
};

/// σ levels of the prebuilt heading tables [deg]; a heading update uses the nearest level in
/// both arithmetics, so fixed and double see the same model.
inline constexpr double kHeadingSigmaLevelsDeg[] = {2, 3, 4.5, 6.5, 9, 13, 18, 25, 35, 50, 70};
inline constexpr std::size_t kHeadingLevels = sizeof(kHeadingSigmaLevelsDeg) / sizeof(double);

/// Index of the level nearest to @p sigma_rad (geometric distance).
inline std::size_t heading_level(double sigma_rad) noexcept
{
	const double deg = sigma_rad * 57.295779513082320876798154814105;
	std::size_t best = 0;
	for (std::size_t i = 1; i < kHeadingLevels; i++) {
		const double mid =
			fx::det::sqrt(kHeadingSigmaLevelsDeg[i - 1] * kHeadingSigmaLevelsDeg[i]);
		if (deg > mid) {
			best = i;
		}
	}
	return best;
}

inline double heading_level_rad(std::size_t level) noexcept
{
	return kHeadingSigmaLevelsDeg[level] / 57.295779513082320876798154814105;
}

// ---------------------------------------------------------------------------------------------
// Arithmetic: fixed point (production)

struct FixedTraits {
	static constexpr const char *name = "fixed";
	static constexpr bool fixed = true;
	using pos_t = fx::q21_10;   ///< position [m], Q21.10 (1/1024 m)
	using hgt_t = std::int16_t; ///< height above the floor [m], Q5.10 (±32 m)
	using rot_t = std::int16_t; ///< a, b of q = s e^{iθ}, Q1.14
	using wt_t = std::uint32_t; ///< weight; the exact integer total stays below 2^32
	static constexpr int kRotFrac = 14;
	static constexpr double kRotOne = 1 << kRotFrac;

	static pos_t pos(double m)
	{
		return fx::to_q10(m);
	}
	static double pos_m(pos_t p)
	{
		return static_cast<double>(p) / fx::kQ10One;
	}
	static hgt_t hgt(double m)
	{
		const std::int32_t v = fx::to_q10(m);
		return static_cast<hgt_t>(v < -32767 ? -32767 : (v > 32767 ? 32767 : v));
	}
	static void rot(double theta, double s, rot_t &a, rot_t &b)
	{
		double sn = 0, c = 0;
		fx::det::sincos(theta, sn, c);
		a = static_cast<rot_t>(fx::round_to_i64(s * c * kRotOne));
		b = static_cast<rot_t>(fx::round_to_i64(s * sn * kRotOne));
	}
	static double rot_a(rot_t a)
	{
		return a / kRotOne;
	}
	static std::uint32_t rot_norm2(rot_t a, rot_t b) // Q2.28
	{
		return static_cast<std::uint32_t>(a * a + b * b);
	}

	// ---- motion: Δ_BEAC = q Δ_AR (a complex product)
	struct Step {
		std::int32_t dx, dy, dz; // Q21.10
		bool moving;
	};
	static Step step(const Motion &m)
	{
		Step s{pos(m.dx), pos(m.dy), pos(m.dz), false};
		s.moving = s.dx != 0 || s.dy != 0 || s.dz != 0;
		return s;
	}
	static void step_m(const Step &s, double d[3])
	{
		d[0] = pos_m(s.dx), d[1] = pos_m(s.dy), d[2] = pos_m(s.dz);
	}
	static Step reverse(const Step &s)
	{
		return {-s.dx, -s.dy, -s.dz, s.moving};
	}
	template <class Z>
	static void move(pos_t &x, pos_t &y, Z &z, rot_t a, rot_t b, const Step &m)
	{
		x += static_cast<pos_t>(
			(std::int64_t{a} * m.dx - std::int64_t{b} * m.dy + (1 << 13)) >> 14);
		y += static_cast<pos_t>(
			(std::int64_t{b} * m.dx + std::int64_t{a} * m.dy + (1 << 13)) >> 14);
		z = static_cast<Z>(z + m.dz);
	}

	/// v g / 2^12 rounded to nearest: noise terms must not drift (a floor would push every
	/// jittered coordinate half a unit down per resampling).
	static std::int64_t q12(std::int64_t v, std::int32_t g)
	{
		return (v * g + 2048) >> 12;
	}

	// ---- noise drawn at resampling: the regularization kernel for copies, plus the epoch's
	// process noise for everyone
	struct Jitter {
		std::int32_t x, y, z;       // Q21.10 per σ
		std::int32_t th;            // binary angle per σ
		std::int32_t s;             // Q12 relative scale per σ
		std::uint32_t smin2, smax2; // Q2.28
	};
	static Jitter jitter_step(double jx, double jy, double jz, double jth, double js,
				  const ProcessModel &pm)
	{
		return {pos(jx),
			pos(jy),
			pos(jz),
			static_cast<std::int32_t>(fx::round_to_i64(jth * fx::kBamPerRad)),
			static_cast<std::int32_t>(fx::round_to_i64(js * 4096)),
			static_cast<std::uint32_t>(
				fx::round_to_i64(pm.scale_min * pm.scale_min * (1 << 28))),
			static_cast<std::uint32_t>(
				fx::round_to_i64(pm.scale_max * pm.scale_max * (1 << 28)))};
	}
	/// One kernel step, drawn from two random words: a displacement and the complex factor
	/// that turns q by the heading step and scales it by 1 + the scale step (Q14).
	struct Kick {
		std::int32_t dx, dy, dz, c, sn;
	};
	static Kick kick(std::uint32_t r1, std::uint32_t r2, const Jitter &j)
	{
		const fx::bam16 d = static_cast<fx::bam16>(q12(j.th, Rng::gauss_q12(r2 << 12)));
		const std::int32_t k =
			4096 + static_cast<std::int32_t>(q12(j.s, Rng::gauss_q12(r2 << 24)));
		return {static_cast<std::int32_t>(q12(j.x, Rng::gauss_q12(r1))),
			static_cast<std::int32_t>(q12(j.y, Rng::gauss_q12(r1 << 12))),
			static_cast<std::int32_t>(q12(j.z, Rng::gauss_q12(r2))),
			static_cast<std::int32_t>(q12(fx::cos_q14(d), k - 4096) + fx::cos_q14(d)),
			static_cast<std::int32_t>(q12(fx::sin_q14(d), k - 4096) + fx::sin_q14(d))};
	}
	[[gnu::always_inline]] static inline void apply(pos_t &x, pos_t &y, hgt_t &z, rot_t &a,
							rot_t &b, const Kick &e, const Jitter &j)
	{
		x += static_cast<pos_t>(e.dx);
		y += static_cast<pos_t>(e.dy);
		z = static_cast<hgt_t>(z + e.dz);
		std::int32_t na = (a * e.c - b * e.sn + (1 << 13)) >> 14;
		std::int32_t nb = (a * e.sn + b * e.c + (1 << 13)) >> 14;
		clamp_scale(na, nb, j.smin2, j.smax2);
		a = static_cast<rot_t>(na);
		b = static_cast<rot_t>(nb);
	}

	/// The epoch's process noise alone (survivors of a resampling): heading drift and an
	/// isotropic position share, from one random word (three 10-bit quantiles).
	struct Nudge {
		std::int32_t dx, dy, c, sn;
	};
	static Nudge nudge(std::uint32_t r, const Jitter &j)
	{
		const fx::bam16 d = static_cast<fx::bam16>(q12(j.th, Rng::gauss_q12(r << 20)));
		return {static_cast<std::int32_t>(q12(j.x, Rng::gauss_q12(r))),
			static_cast<std::int32_t>(q12(j.y, Rng::gauss_q12(r << 10))),
			fx::cos_q14(d), fx::sin_q14(d)};
	}
	[[gnu::always_inline]] static inline void apply(pos_t &x, pos_t &y, rot_t &a, rot_t &b,
							const Nudge &e)
	{
		x += static_cast<pos_t>(e.dx);
		y += static_cast<pos_t>(e.dy);
		const std::int32_t na = (a * e.c - b * e.sn + (1 << 13)) >> 14;
		const std::int32_t nb = (a * e.sn + b * e.c + (1 << 13)) >> 14;
		a = static_cast<rot_t>(na);
		b = static_cast<rot_t>(nb);
	}
	static void process(pos_t &x, pos_t &y, rot_t &a, rot_t &b, std::uint32_t r,
			    const Jitter &j)
	{
		apply(x, y, a, b, nudge(r, j));
	}

	/// Keep s in [smin, smax] by nudging |q| 1/64 at a time (no divide).
	static void clamp_scale(std::int32_t &a, std::int32_t &b, std::uint32_t lo2,
				std::uint32_t hi2)
	{
		for (int it = 0; it < 32; it++) {
			const std::uint32_t n2 = static_cast<std::uint32_t>(a * a + b * b);
			if (n2 > hi2) {
				a -= a >> 6, b -= b >> 6;
			} else if (n2 < lo2) {
				a += a >> 6, b += b >> 6;
			} else {
				return;
			}
		}
	}

	// ---- likelihood tables: Q0.16 factors (65,535 = 1) over a grid of the argument
	static constexpr int kRangeStepShift = 0; // one entry per Q10 unit (1/1024 m)
	static constexpr double kRangeMin = -1.5; // [m]
	static constexpr double kRangeMax = 4.5;
	static constexpr int kRangeEntries = static_cast<int>((kRangeMax - kRangeMin) * 1024);
	static constexpr int kHeightStepShift = 0;  // one entry per Q10 unit (1/1024 m)
	static constexpr double kHeightBelow = 1.5; // floor - 1.5 m .. floor + 4.5 m
	static constexpr int kHeightEntries = 6 * 1024;

	static std::uint16_t q16(double f)
	{
		const std::int64_t v = fx::round_to_i64(f * 65535.0);
		return static_cast<std::uint16_t>(v < 1 ? 1 : (v > 65535 ? 65535 : v));
	}

	struct RangeTable {
		std::vector<std::uint16_t> lik;
		std::uint16_t outside;
	};
	static RangeTable range_table(const RangeModel &rm)
	{
		// One entry past the grid holds the value outside it, so a lookup clamps its index
		// instead of branching.
		RangeTable t{std::vector<std::uint16_t>(kRangeEntries + 1), 0};
		const double peak = rm.peak();
		for (int i = 0; i < kRangeEntries; i++) {
			const double e =
				kRangeMin + i / 1024.0; // the likelihood at each Q10 value of e
			t.lik[static_cast<std::size_t>(i)] = q16(rm.density(e) / peak);
		}
		t.outside = q16(rm.density(1e3) / peak);
		t.lik[kRangeEntries] = t.outside;
		return t;
	}
	struct HeightTable {
		std::vector<std::uint16_t> f;
		std::int32_t z0; // table origin relative to the floor, Q10
	};
	static HeightTable height_table(const HeightModel &hm)
	{
		HeightTable t{std::vector<std::uint16_t>(kHeightEntries), pos(-kHeightBelow)};
		for (int i = 0; i < kHeightEntries; i++) {
			const double z = hm.floor_z_m - kHeightBelow + i / 1024.0;
			t.f[static_cast<std::size_t>(i)] = q16(hm.factor(z));
		}
		return t;
	}

	/**
	 * One range measurement's likelihood as a function of the squared distance d² — so a
	 * particle needs no square root. Per measurement, kD2Entries cells of 2^sh units of d²
	 * (1/1024² m²) span the distances where the likelihood varies, r − 4.5 m .. r + 1.5 m;
	 * each cell holds the likelihood at its centre, read from the Q10 table of e = r − d, and
	 * one more cell holds the value outside. A cell is Δd = 2^sh / (2 d) wide: 0.5-1 mm near
	 * d = r for any r up to 30 m, coarser only far out in the flat NLOS tail.
	 */
	static constexpr int kD2Entries = 2048;
	struct RangeStep {
		pos_t bx, by, bz;
		std::uint64_t lo; // d² at the first cell
		int sh;           // log2 of the cell width in d² units
		const std::uint16_t *lik;
	};
	/// @p bz_rel: the beacon's height above the floor (particles store z that way).
	/// @p scratch: kD2Entries + 1 entries, the per-measurement table.
	static RangeStep range_step(double bx, double by, double bz_rel, double r,
				    const RangeTable &t, std::uint16_t *scratch)
	{
		const double ru = r * fx::kQ10One; // [1/1024 m]
		// the distances that matter: e = r − d in [kRangeMin, kRangeMax)
		double d_min = ru - kRangeMax * fx::kQ10One, d_max = ru - kRangeMin * fx::kQ10One;
		d_min = d_min > 0 ? d_min : 0;
		const std::uint64_t lo = static_cast<std::uint64_t>(d_min * d_min);
		const double span = d_max * d_max - static_cast<double>(lo);
		int sh = 0;
		while (static_cast<double>(std::uint64_t{kD2Entries} << sh) < span && sh < 40) {
			sh++;
		}
		// Cell centres step by an exact power of two (all sums exact in double); the
		// e-table index is e − kRangeMin in Q10, rounded: (ru − kRangeMin·1024 + ½) − d,
		// truncated. d ≤ ru − kRangeMin·1024 keeps it ≥ 0 up to rounding.
		const double cell = static_cast<double>(std::uint64_t{1} << sh);
		const double top = ru - kRangeMin * fx::kQ10One + 0.5;
		double d2c = static_cast<double>(lo) + 0.5 * cell;
		const std::uint16_t *lik = t.lik.data();
		for (int k = 0; k < kD2Entries; k++) {
			// IEEE sqrt is correctly rounded on every platform: the same table everywhere
			const double x = top - std::sqrt(d2c);
			const std::int32_t i = x > 0 ? static_cast<std::int32_t>(x) : 0;
			scratch[k] = lik[i < kRangeEntries ? i : kRangeEntries];
			d2c += cell;
		}
		scratch[kD2Entries] = t.outside;
		return {pos(bx), pos(by), pos(bz_rel), lo, sh, scratch};
	}
	/// Range likelihood factor (Q0.16) of a particle at (x, y, z).
	static std::uint32_t range_factor(pos_t x, pos_t y, std::int32_t z, const RangeStep &rs)
	{
		// In 1/1024 m each offset up to 64 m squares into 32 bits (unsigned), their sum in 64.
		const std::int32_t ex = x - rs.bx, ey = y - rs.by, ez = z - rs.bz;
		const std::uint32_t ux = static_cast<std::uint32_t>(ex),
				    uy = static_cast<std::uint32_t>(ey),
				    uz = static_cast<std::uint32_t>(ez);
		// The 32-bit unsigned square is exact for a negative offset too (mod 2^32), where a
		// square in 64 bits of the same unsigned value would not be.
		// NOLINTBEGIN(bugprone-implicit-widening-of-multiplication-result)
		const std::uint64_t d2 =
			std::uint64_t{ux * ux} + std::uint64_t{uy * uy} + std::uint64_t{uz * uz};
		// NOLINTEND(bugprone-implicit-widening-of-multiplication-result)
		// below the first cell wraps to a huge index: both sides clamp to the outside cell
		const std::uint64_t idx = (d2 - rs.lo) >> rs.sh;
		return rs.lik[idx < std::uint64_t{kD2Entries} ? idx : std::uint64_t{kD2Entries}];
	}
	static std::uint32_t height_factor(std::int32_t z, const HeightTable &t)
	{
		std::uint32_t idx = static_cast<std::uint32_t>(z - t.z0) >> kHeightStepShift;
		idx = idx < static_cast<std::uint32_t>(kHeightEntries) ? idx : kHeightEntries - 1;
		return t.f[idx];
	}

	// ---- heading likelihood: indexed by the sine of the difference (cross product), one
	// table for the front half-circle (cos > 0) and one for the back
	static constexpr int kHeadingBits = 10;
	struct HeadingTable {
		std::vector<std::uint16_t> front, back;
	};
	static HeadingTable heading_table(const HeadingModel &hm, double sigma_rad)
	{
		const std::size_t n = std::size_t{1} << kHeadingBits;
		HeadingTable t{std::vector<std::uint16_t>(n), std::vector<std::uint16_t>(n)};
		for (std::size_t i = 0; i < n; i++) {
			const double sn = -1.0 + 2.0 * (static_cast<double>(i) + 0.5) /
							 static_cast<double>(n);
			const double d = fx::det::atan2(sn, fx::det::sqrt(1 - sn * sn)); // asin
			t.front[i] = q16(hm.factor(d, sigma_rad));
			t.back[i] = q16(hm.factor(d >= 0 ? fx::det::kPi - d : -fx::det::kPi - d,
						  sigma_rad));
		}
		return t;
	}
	struct HeadingStep {
		std::int32_t c, s;   // unit vector of the measured θ, Q1.14
		std::uint32_t inv_s; // 2^16 / s̄ in Q16, to normalize the cross product
	};
	static HeadingStep heading_step(double theta, double s_mean)
	{
		double sn = 0, c = 0;
		fx::det::sincos(theta, sn, c);
		return {static_cast<std::int32_t>(fx::round_to_i64(c * kRotOne)),
			static_cast<std::int32_t>(fx::round_to_i64(sn * kRotOne)),
			static_cast<std::uint32_t>(fx::round_to_i64(65536.0 / s_mean))};
	}
	static std::uint32_t heading_factor(rot_t a, rot_t b, const HeadingStep &h,
					    const HeadingTable &t)
	{
		const std::int32_t cross = b * h.c - a * h.s; // s sin(θ − θm), Q2.28
		const std::int32_t dot = a * h.c + b * h.s;
		std::int64_t u = (std::int64_t{cross} * h.inv_s) >> 16; // sin(θ − θm), Q2.28
		u = u < -(1 << 28) ? -(1 << 28) : (u >= (1 << 28) ? (1 << 28) - 1 : u);
		const std::size_t idx =
			static_cast<std::size_t>((u + (1 << 28)) >> (29 - kHeadingBits));
		return dot >= 0 ? t.front[idx] : t.back[idx];
	}
};

// ---------------------------------------------------------------------------------------------
// Arithmetic: double (reference)

struct DoubleTraits {
	static constexpr const char *name = "double";
	static constexpr bool fixed = false;
	using pos_t = double;
	using hgt_t = double;
	using rot_t = double;
	using wt_t = double;

	static pos_t pos(double m)
	{
		return m;
	}
	static double pos_m(pos_t p)
	{
		return p;
	}
	static hgt_t hgt(double m)
	{
		return m;
	}
	static void rot(double theta, double s, rot_t &a, rot_t &b)
	{
		a = s * std::cos(theta);
		b = s * std::sin(theta);
	}
	static double rot_a(rot_t a)
	{
		return a;
	}

	struct Step {
		double dx, dy, dz;
		bool moving;
	};
	static Step step(const Motion &m)
	{
		return {m.dx, m.dy, m.dz, m.dx != 0 || m.dy != 0 || m.dz != 0};
	}
	static void step_m(const Step &s, double d[3])
	{
		d[0] = s.dx, d[1] = s.dy, d[2] = s.dz;
	}
	static Step reverse(const Step &s)
	{
		return {-s.dx, -s.dy, -s.dz, s.moving};
	}
	static void move(pos_t &x, pos_t &y, hgt_t &z, rot_t a, rot_t b, const Step &m)
	{
		x += a * m.dx - b * m.dy;
		y += b * m.dx + a * m.dy;
		z += m.dz;
	}

	static double g(std::uint32_t r)
	{
		return Rng::gauss_q12(r) / double(fx::kGaussOne);
	}

	struct Jitter {
		double x, y, z, th, s, smin, smax;
	};
	static Jitter jitter_step(double jx, double jy, double jz, double jth, double js,
				  const ProcessModel &pm)
	{
		// the same quantization as the fixed path's, so both draw the same values
		const double x = FixedTraits::pos_m(FixedTraits::pos(jx));
		const double y = FixedTraits::pos_m(FixedTraits::pos(jy));
		const double z = FixedTraits::pos_m(FixedTraits::pos(jz));
		return {x, y, z, jth, js, pm.scale_min, pm.scale_max};
	}
	struct Kick {
		double dx, dy, dz, c, sn;
	};
	static Kick kick(std::uint32_t r1, std::uint32_t r2, const Jitter &j)
	{
		const double d = j.th * g(r2 << 12);
		const double k = 1.0 + j.s * g(r2 << 24);
		return {j.x * g(r1), j.y * g(r1 << 12), j.z * g(r2), std::cos(d) * k,
			std::sin(d) * k};
	}
	static void apply(pos_t &x, pos_t &y, hgt_t &z, rot_t &a, rot_t &b, const Kick &e,
			  const Jitter &j)
	{
		x += e.dx;
		y += e.dy;
		z += e.dz;
		double na = a * e.c - b * e.sn, nb = a * e.sn + b * e.c;
		const double s = std::sqrt(na * na + nb * nb);
		if (s > j.smax || s < j.smin) {
			const double f = (s > j.smax ? j.smax : j.smin) / s;
			na *= f, nb *= f;
		}
		a = na;
		b = nb;
	}

	struct Nudge {
		double dx, dy, c, sn;
	};
	static Nudge nudge(std::uint32_t r, const Jitter &j)
	{
		const double d = j.th * g(r << 20);
		return {j.x * g(r), j.y * g(r << 10), std::cos(d), std::sin(d)};
	}
	static void apply(pos_t &x, pos_t &y, rot_t &a, rot_t &b, const Nudge &e)
	{
		x += e.dx;
		y += e.dy;
		const double na = a * e.c - b * e.sn, nb = a * e.sn + b * e.c;
		a = na;
		b = nb;
	}
	static void process(pos_t &x, pos_t &y, rot_t &a, rot_t &b, std::uint32_t r,
			    const Jitter &j)
	{
		apply(x, y, a, b, nudge(r, j));
	}

	struct RangeTable {
		RangeModel model;
		double peak;
	};
	static RangeTable range_table(const RangeModel &rm)
	{
		return {rm, rm.peak()};
	}
	struct HeightTable {
		HeightModel model;
	};
	static HeightTable height_table(const HeightModel &hm)
	{
		return {hm};
	}

	struct RangeStep {
		double bx, by, bz, r;
		const RangeTable *tab;
	};
	static RangeStep range_step(double bx, double by, double bz_rel, double r,
				    const RangeTable &t, std::uint16_t *)
	{
		return {bx, by, bz_rel, r, &t};
	}
	// Every factor has the fixed path's floor of one Q0.16 step: no particle ever gets exactly
	// zero weight, so no single measurement can wipe out the cloud (one model, both arithmetics).
	static double floor16(double f)
	{
		return f < 1.0 / 65535 ? 1.0 / 65535 : f;
	}
	static double range_factor(pos_t x, pos_t y, hgt_t z, const RangeStep &rs)
	{
		const double ex = x - rs.bx, ey = y - rs.by, ez = z - rs.bz;
		return floor16(
			rs.tab->model.density(rs.r - std::sqrt(ex * ex + ey * ey + ez * ez)) /
			rs.tab->peak);
	}
	/// @p z relative to the floor
	static double height_factor(hgt_t z, const HeightTable &t)
	{
		return floor16(t.model.factor(z + t.model.floor_z_m));
	}

	struct HeadingTable {
		HeadingModel model;
		double sigma;
	};
	static HeadingTable heading_table(const HeadingModel &hm, double sigma_rad)
	{
		return {hm, sigma_rad};
	}
	struct HeadingStep {
		double theta;
	};
	static HeadingStep heading_step(double theta, double)
	{
		return {theta};
	}
	static double heading_factor(rot_t a, rot_t b, const HeadingStep &h, const HeadingTable &t)
	{
		const double d = std::remainder(std::atan2(b, a) - h.theta, 2 * M_PI);
		return floor16(t.model.factor(d, t.sigma));
	}
};

// ---------------------------------------------------------------------------------------------

/**
 * Systematic resampling counts (Kitagawa 1996), in place: @p n weights, @p stride bytes apart
 * starting at @p w, are replaced by how many copies each particle gets. @p u: 32 random bits for
 * the common offset. The counts always sum to exactly @p n.
 *
 * Integer weights (total < 2^32): pointer k sits at k T + ⌊u T / 2^32⌋ and particle i owns
 * [n cum_{i−1}, n cum_i), so pointers are exactly T apart, intervals exactly n w_i wide and the
 * counts exact: |count_i − n w_i / T| < 1. Double weights: the same walk in floating point, with
 * any pointer rounding leaves at the end given to the last particle.
 */
template <class W>
void systematic_counts(W *w, std::size_t stride, std::size_t n, std::uint32_t u,
		       std::conditional_t<std::is_integral_v<W>, std::uint64_t, double> tot)
{
	auto at = [&](std::size_t i) -> W & {
		return *reinterpret_cast<W *>(reinterpret_cast<char *>(w) + i * stride);
	};
	std::size_t k = 0;
	if constexpr (std::is_integral_v<W>) {
		// Pointer n − 1 sits below n T, the end of the last interval, and pointer n at or
		// past it: exactly n pointers land, so the walk needs no bound on k.
		const std::uint64_t N = n;
		std::uint64_t ptr = (std::uint64_t{u} * tot) >> 32, cum = 0;
		const std::uint64_t first = ptr;
		for (std::size_t i = 0; i < n; i++) {
			cum += at(i);
			const std::uint64_t lim = cum * N;
			W c = 0;
			while (ptr < lim) {
				c++;
				ptr += tot;
			}
			at(i) = c;
		}
		k = tot ? static_cast<std::size_t>((ptr - first) / tot) : 0;
	} else {
		const double step = tot / static_cast<double>(n);
		double ptr = static_cast<double>(u) * (1.0 / 4294967296.0) * step, cum = 0;
		for (std::size_t i = 0; i < n; i++) {
			cum += at(i);
			double c = 0;
			while (k < n && ptr < cum) {
				c += 1;
				k++;
				ptr += step;
			}
			at(i) = c;
		}
	}
	if (k < n) {
		at(n - 1) += static_cast<W>(n - k);
	}
}

/// The same, summing the weights first.
template <class W> void systematic_counts(W *w, std::size_t stride, std::size_t n, std::uint32_t u)
{
	std::conditional_t<std::is_integral_v<W>, std::uint64_t, double> tot = 0;
	for (std::size_t i = 0; i < n; i++) {
		tot += *reinterpret_cast<const W *>(reinterpret_cast<const char *>(w) + i * stride);
	}
	systematic_counts(w, stride, n, u, tot);
}

/**
 * The particle cloud and its operations (paper §IV: initialization, motion update,
 * measurement update, resampling). Storage is structure-of-arrays, allocated once.
 *
 * Weights: in FixedTraits an unsigned 32-bit integer per particle whose exact integer total
 * stays below 2^32; normalization is a power-of-two shift folded into the next update (no
 * divide per particle). In DoubleTraits a double, normalized by one reciprocal per update.
 */
template <class T> class ParticleFilter
{
      public:
	using pos_t = typename T::pos_t;
	using hgt_t = typename T::hgt_t;
	using rot_t = typename T::rot_t;
	using wt_t = typename T::wt_t;
	static constexpr bool kFixed = T::fixed;

	/// One particle. FixedTraits: x, y, w (3 × 4 bytes), z above the floor, a, b (3 × 2
	/// bytes): 18 bytes, 20 with alignment. x, y, z are its position at the start of the
	/// current epoch.
	struct P {
		pos_t x, y;
		wt_t w;
		hgt_t z;
		rot_t a, b;
	};

	/**
	 * @param n       number of particles. Precondition: 0 < n <= 2^17.
	 * @param ranges  one range model per NLOS class (predict_update's @c table).
	 *                Precondition: not empty.
	 */
	ParticleFilter(std::size_t n, std::uint64_t seed, const ProcessModel &pm,
		       const std::vector<RangeModel> &ranges, const HeightModel &hm,
		       const HeadingModel &headm)
	    : n_(n), rng_(seed), pm_(pm), hm_(hm), p_(n), height_tab_(T::height_table(hm))
	{
		LS_ENSURE(n > 0 && n <= (1u << 17), "particle count out of range");
		LS_ENSURE(!ranges.empty(), "at least one range model");
		for (const auto &m : ranges) {
			range_tab_.push_back(T::range_table(m));
		}
		for (std::size_t l = 0; l < kHeadingLevels; l++) {
			heading_tab_.push_back(T::heading_table(headm, heading_level_rad(l)));
		}
		stride_ = n >= 8192 ? 16 : (n >= 4096 ? 8 : (n >= 1024 ? 4 : 1));
		reset_weights();
	}

	std::size_t size() const noexcept
	{
		return n_;
	}
	std::size_t range_classes() const noexcept
	{
		return range_tab_.size();
	}
	Rng &rng() noexcept
	{
		return rng_;
	}
	const ProcessModel &process_model() const noexcept
	{
		return pm_;
	}

	/// Bytes of state per particle (all this class allocates per particle).
	static constexpr std::size_t bytes_per_particle()
	{
		return sizeof(P);
	}

	/// Set particle @p i (initialization). Call reset_weights() after a batch.
	void set(std::size_t i, const ParticleD &p) noexcept
	{
		materialize();
		p_[i].x = T::pos(p.x);
		p_[i].y = T::pos(p.y);
		p_[i].z = T::hgt(p.z - hm_.floor_z_m);
		T::rot(p.theta, clamp_scale(p.s), p_[i].a, p_[i].b);
		stats_valid_ = false;
	}
	ParticleD get(std::size_t i) const noexcept
	{
		pos_t x, y;
		hgt_t z;
		position(p_[i], x, y, z);
		const double a = T::rot_a(p_[i].a), b = T::rot_a(p_[i].b);
		return {T::pos_m(x), T::pos_m(y), T::pos_m(z) + hm_.floor_z_m, fx::det::atan2(b, a),
			fx::det::sqrt(a * a + b * b)};
	}
	/// Normalized weight of particle @p i (the weights sum to 1).
	double weight(std::size_t i) const noexcept
	{
		return static_cast<double>(p_[i].w) / static_cast<double>(total());
	}
	wt_t raw_weight(std::size_t i) const noexcept
	{
		return p_[i].w;
	}
	/// Exact total of the raw weights (an integer for FixedTraits).
	auto total() const noexcept
	{
		std::conditional_t<kFixed, std::uint64_t, double> t = 0;
		for (const auto &q : p_) {
			t += q.w;
		}
		return t;
	}

	wt_t uniform_weight() const noexcept
	{
		if constexpr (kFixed) {
			return n_ ? static_cast<wt_t>(0xFFFFFFFFu / n_)
				  : wt_t{0}; // (n_ is never 0)
		} else {
			return n_ ? 1.0 / static_cast<double>(n_) : 0.0;
		}
	}

	/// Uniform weights: ⌊(2^32 − 1)/N⌋ each (fixed) or 1/N (double).
	void reset_weights() noexcept
	{
		if constexpr (kFixed) {
			const wt_t u = uniform_weight();
			for (auto &q : p_) {
				q.w = u;
			}
			prev_total_ = std::uint64_t{u} * n_;
		} else {
			for (auto &q : p_) {
				q.w = 1.0 / static_cast<double>(n_);
			}
			norm_ = 1.0;
		}
		stats_valid_ = false;
	}

	/**
	 * Motion update followed by a range measurement update, in one pass (the hot path).
	 * @param m          VIO motion since the previous update
	 * @param beacon     beacon position in F_BEAC [m]
	 * @param range_m    measured range, bias-corrected [m]
	 * @param table      range-likelihood class (NLOS level). Precondition: < range_classes().
	 * @param use_height apply the height prior in this update
	 * @return the marginal likelihood of the measurement under the cloud, Σ w L H / Σ w, in
	 *         [0, 1]: near 1 when the particles agree with it, near the likelihood's floor when
	 *         none does (lost detection)
	 */
	double predict_update(const Motion &m, const double beacon[3], double range_m,
			      std::size_t table, bool use_height) noexcept
	{
		accumulate(m);
		advance(m);
		const auto es = epoch_;
		const auto rs = T::range_step(
			beacon[0], beacon[1], beacon[2] - hm_.floor_z_m, range_m,
			range_tab_[table < range_tab_.size() ? table : 0], d2_tab_.data());
		const auto &ht = height_tab_;
		P *__restrict pp = p_.data();
		const double norm = norm_;
		Acc acc{};
		// Pass 1, every particle: where it is now, its new weight, the exact total. Only the
		// weight is stored.
		// The ESS comes from every particle too: it decides when to resample, and a sample of
		// the weights misjudges it.
		std::conditional_t<kFixed, std::uint64_t, double> tot = 0, tot2 = 0;
		if (use_height) {
			for (std::size_t i = 0; i < n_; i++) {
				P &q = pp[i];
				pos_t x = q.x, y = q.y;
				hgt_t z = q.z;
				T::move(x, y, z, q.a, q.b, es);
				const wt_t w = reweigh(q.w, T::range_factor(x, y, z, rs),
						       T::height_factor(z, ht), norm);
				q.w = w;
				tot += w;
				tot2 += sq(w);
			}
		} else {
			for (std::size_t i = 0; i < n_; i++) {
				P &q = pp[i];
				pos_t x = q.x, y = q.y;
				hgt_t z = q.z;
				T::move(x, y, z, q.a, q.b, es);
				const wt_t w = reweigh1(q.w, T::range_factor(x, y, z, rs), norm);
				q.w = w;
				tot += w;
				tot2 += sq(w);
			}
		}
		acc.set_total(tot);
		acc.set_total2(tot2);
		// Pass 2, every stride-th particle: the sums for the estimate.
		for (std::size_t i = 0; i < n_; i += stride_) {
			pos_t x, y;
			hgt_t z;
			position(pp[i], x, y, z);
			acc.add(pp[i], x, y, z);
		}
		return finish(acc);
	}

	/// Motion only (no range for a while): nothing to do but remember it.
	void predict(const Motion &m) noexcept
	{
		accumulate(m);
		advance(m);
		stats_valid_ = false;
	}

	/// Draw the process noise accumulated since the last draw, without resampling (the
	/// estimator calls this when no resampling happened for a while).
	void diffuse() noexcept
	{
		if (diff_.dt <= 0 && diff_.extra_theta_var <= 0) {
			return;
		}
		const auto j = process_jitter();
		Rng rng = rng_;
		for (auto &q : p_) {
			materialize(q);
			T::process(q.x, q.y, q.a, q.b, rng.next(), j);
		}
		rng_ = rng;
		start_epoch();
		diff_ = Diffusion{};
		stats_valid_ = false;
	}
	const Diffusion &pending_diffusion() const noexcept
	{
		return diff_;
	}

	/**
	 * Heading measurement (paper Eq. 4 as a likelihood): reweigh each particle by how well its
	 * θ matches @p theta_meas, spread @p sigma_rad (quantized to the nearest table level).
	 * @return marginal likelihood, as predict_update()
	 */
	double update_heading(double theta_meas, double sigma_rad) noexcept
	{
		const auto &tab = heading_tab_[heading_level(sigma_rad)];
		const auto hs = T::heading_step(theta_meas, stats().s_mean);
		Acc acc{};
		for (std::size_t i = 0; i < n_; i++) {
			const wt_t w =
				reweigh(p_[i].w, T::heading_factor(p_[i].a, p_[i].b, hs, tab),
					unit(), norm_);
			p_[i].w = w;
			acc.total(w);
			if ((i & (stride_ - 1)) == 0) {
				pos_t x, y;
				hgt_t z;
				position(p_[i], x, y, z);
				acc.add(p_[i], x, y, z);
			}
		}
		return finish(acc);
	}

	/**
	 * Heading measurement whose value depends on each particle's position (a map lookup per
	 * particle, while the cloud is still wide). @p at(x, y, theta, sigma) returns false where
	 * the map says nothing (factor 1). Costly: for the converging phase only.
	 */
	template <class F> double update_heading_each(F &&at) noexcept
	{
		const double s_mean = stats().s_mean;
		Acc acc{};
		for (std::size_t i = 0; i < n_; i++) {
			double th_meas = 0, sigma = 0;
			wt_t f = unit();
			pos_t x, y;
			hgt_t z;
			position(p_[i], x, y, z);
			if (at(T::pos_m(x), T::pos_m(y), th_meas, sigma)) {
				f = T::heading_factor(p_[i].a, p_[i].b,
						      T::heading_step(th_meas, s_mean),
						      heading_tab_[heading_level(sigma)]);
			}
			const wt_t w = reweigh(p_[i].w, f, unit(), norm_);
			p_[i].w = w;
			acc.total(w);
			if ((i & (stride_ - 1)) == 0) {
				acc.add(p_[i], x, y, z);
			}
		}
		return finish(acc);
	}

	/**
	 * Give a random share @p share of the particles a new heading from @p draw(x, y) (their
	 * positions, weights and scales stay): the injection step of augmented MCL.
	 * @return how many were redrawn
	 */
	template <class F> std::size_t redraw_headings(double share, F &&draw) noexcept
	{
		if (!(share > 0)) {
			return 0;
		}
		materialize(); // positions depend on q within an epoch
		const std::uint32_t thr =
			share >= 1 ? 0xFFFFFFFFu : static_cast<std::uint32_t>(share * 4294967296.0);
		std::size_t k = 0;
		for (std::size_t i = 0; i < n_; i++) {
			if (rng_.next() < thr) {
				const ParticleD p = get(i);
				T::rot(draw(p.x, p.y), p.s, p_[i].a, p_[i].b);
				k++;
			}
		}
		stats_valid_ = false;
		return k;
	}

	/**
	 * Statistics of the cloud: means and ESS as of now; the spread (variances, scale) as of
	 * the last refresh_spread() — which every resample() does, so it is at most a few updates
	 * old.
	 */
	const CloudStats &stats() noexcept
	{
		if (!stats_valid_) {
			Acc acc{};
			for (std::size_t i = 0; i < n_; i++) {
				acc.total(p_[i].w);
				if ((i & (stride_ - 1)) == 0) {
					pos_t x, y;
					hgt_t z;
					position(p_[i], x, y, z);
					acc.add(p_[i], x, y, z);
				}
			}
			summarize(acc);
		}
		return stats_;
	}

	/// Recompute the spread (variances, scale mean and variance) from the current cloud.
	const CloudStats &refresh_spread() noexcept
	{
		stats();
		second_moments();
		return stats_;
	}

	double ess_fraction() noexcept
	{
		return stats().ess / static_cast<double>(n_);
	}

	/**
	 * Systematic resampling (Kitagawa 1996), O(N) and in place: copy counts are computed into
	 * the weight array, then extra copies overwrite the particles that got none. Exactly N
	 * copies are made (exact integer arithmetic in FixedTraits). Copies, not originals, are
	 * jittered with a kernel of @p h times the cloud's spread per dimension (regularized PF),
	 * so duplicates diverge even while the phone stands still. Weights leave uniform. With
	 * @p adapt false the scale gets no kernel.
	 */
	void resample(double h, bool adapt = true) noexcept
	{
		// Pass 1: copy counts into the weights, and (from the weights before they are
		// overwritten) the cloud's spread, which sizes the kernel and is kept as the statistics.
		count_copies();
		const CloudStats &st = stats_;
		const double sth = st.theta_sigma();
		// Process noise is drawn once its epoch has lasted pm_.noise_interval_s (variances add,
		// so drawing it later changes nothing but the cost); until then copies get the kernel
		// only, and survivors are not touched at all.
		const bool noisy = diff_.dt >= pm_.noise_interval_s;
		const auto jp = noisy ? process_jitter() : T::jitter_step(0, 0, 0, 0, 0, pm_);
		const double pp = noisy ? jp_pos_ : 0.0, pth = noisy ? jp_th_ : 0.0;
		const auto jc =
			T::jitter_step(hyp(h * std::sqrt(st.vx), pp), hyp(h * std::sqrt(st.vy), pp),
				       hyp(h * std::sqrt(st.vz), pp * pm_.height_share),
				       hyp(h * (sth < 1.0 ? sth : 1.0), pth),
				       adapt ? h * std::sqrt(st.s_var) / st.s_mean : 0.0, pm_);
		if (noisy) {
			diff_ = Diffusion{};
		}
		// Pass 2: each survivor keeps its slot, its extra copies fill the slots of particles
		// that got none (jittered), and the weights become uniform — in place, one pass,
		// collecting the new cloud's sums on the way. A copy placed ahead of the scan is
		// marked so the scan takes it for done.
		if (noisy) {
			scatter<true>(jc, jp);
		} else {
			scatter<false>(jc, jp);
		}
		if constexpr (kFixed) {
			prev_total_ = std::uint64_t{uniform_weight()} * n_;
		} else {
			norm_ = 1.0;
		}
	}

	/// Distinct particles that survived the last resample().
	std::size_t last_resample_distinct() const noexcept
	{
		return last_distinct_;
	}

      private:
	/**
	 * Resampling's pass 2. Noisy: every particle is brought to the end of the epoch and gets
	 * the epoch's process noise, and a new epoch starts. Quiet: survivors stay as stored
	 * (epoch start, same q), and a copy, jittered at its current position, is stored back at
	 * the epoch start along its own new q — so the epoch continues for everyone and a quiet
	 * resampling costs a survivor nothing but its new weight.
	 */
	template <bool Noisy>
	void scatter(const typename T::Jitter &jc, const typename T::Jitter &jp) noexcept
	{
		const wt_t u = uniform_weight();
		const wt_t placed = kFixed ? static_cast<wt_t>(0xFFFFFFFFu) : static_cast<wt_t>(-1);
		// The height prior gives no gradient to a cloud that is wholly outside the band (every
		// particle gets the same floor): a particle more than 5 edge σ outside is put back at
		// the edge, where the prior says it must be. (Quiet survivors keep their z: the next
		// noisy resampling or a copy of theirs catches them.)
		const auto z_lim = height_limits();
		const std::size_t mask = stride_ - 1;
		const auto back = T::reverse(epoch_); // from "now" back to the epoch start
		Acc acc{};
		Rng rng = rng_;
		std::size_t hole = 0, distinct = 0;
		// The kernel's steps (and the epoch's process noise) come from codebooks drawn once
		// per resampling, which the copies (and survivors) take in turn from a random start.
		const std::size_t bmask = fill_books<Noisy>(rng, jc, jp);
		std::uint32_t kix = rng.next(), pix = rng.next();
		for (std::size_t i = 0; i < n_; i++) {
			P &o = p_[i];
			if (o.w == placed) {
				o.w = u;
				continue;
			}
			const std::uint32_t c = copies(i);
			if (c == 0) {
				continue;
			}
			distinct++;
			const bool sampled = (i & mask) == 0;
			// o's position now: materialized in place when noisy, on the side when quiet
			// (and only if a copy or the statistics need it)
			pos_t x = 0, y = 0;
			hgt_t z = 0;
			if constexpr (Noisy) {
				materialize(o);
				o.z = z_lim.clamp(o.z);
				x = o.x, y = o.y, z = o.z;
			} else if (c > 1 || sampled) {
				position(o, x, y, z);
			}
			for (std::uint32_t extra = c; extra > 1; extra--) {
				while (p_[hole].w != 0) { // a slot with no copies is a hole
					hole++;
				}
				P &d = p_[hole];
				d.x = x, d.y = y, d.z = z, d.a = o.a, d.b = o.b;
				T::apply(d.x, d.y, d.z, d.a, d.b, book_[kix++ & bmask], jc);
				d.z = z_lim.clamp(d.z);
				if ((hole & mask) == 0) {
					acc.add(d, d.x, d.y, d.z, u);
				}
				if constexpr (!Noisy) {
					T::move(d.x, d.y, d.z, d.a, d.b, back);
				}
				d.w = hole < i ? u : placed;
			}
			if constexpr (Noisy) {
				T::apply(o.x, o.y, o.a, o.b, pbook_[pix++ & bmask]);
				x = o.x, y = o.y;
			}
			o.w = u;
			if (sampled) {
				acc.add(o, x, y, z, u);
			}
		}
		if constexpr (Noisy) {
			start_epoch();
		}
		last_distinct_ = distinct;
		if constexpr (kFixed) {
			acc.set_total(std::uint64_t{u} * n_);
		} else {
			acc.set_total(u * static_cast<double>(n_));
		}
		rng_ = rng;
		summarize(acc); // means of the new cloud; the spread in stats_ is kept
	}

	/// Draw the codebooks for one resampling (their size: a power of two near N/8, 64 to
	/// 1,024); returns the index mask.
	template <bool Noisy>
	std::size_t fill_books(Rng &rng, const typename T::Jitter &jc,
			       const typename T::Jitter &jp) noexcept
	{
		std::size_t n = 64;
		while (n < 1024 && n * 16 <= n_) {
			n *= 2;
		}
		book_.resize(n);
		for (auto &e : book_) {
			const std::uint32_t r1 = rng.next(), r2 = rng.next();
			e = T::kick(r1, r2, jc);
		}
		// A book's steps are centred: every copy takes one, so the cloud's mean moves by what
		// the book's mean is, σ/√n where independent steps would move it by σ/√N.
		center(
			book_, [](auto &e) -> auto & { return e.dx; });
		center(
			book_, [](auto &e) -> auto & { return e.dy; });
		center(
			book_, [](auto &e) -> auto & { return e.dz; });
		if constexpr (Noisy) {
			pbook_.resize(n);
			for (auto &e : pbook_) {
				e = T::nudge(rng.next(), jp);
			}
			center(
				pbook_, [](auto &e) -> auto & { return e.dx; });
			center(
				pbook_, [](auto &e) -> auto & { return e.dy; });
		}
		return n - 1;
	}

	/// Subtract the mean of one field over a book (rounded to nearest in fixed point).
	template <class B, class F> static void center(B &book, F field) noexcept
	{
		if constexpr (kFixed) {
			std::int64_t sum = 0;
			for (auto &e : book) {
				sum += field(e);
			}
			const auto n = static_cast<std::int64_t>(book.size());
			const std::int64_t m = sum >= 0 ? (sum + n / 2) / n : -((n / 2 - sum) / n);
			for (auto &e : book) {
				field(e) = static_cast<std::int32_t>(field(e) - m);
			}
		} else {
			double sum = 0;
			for (auto &e : book) {
				sum += field(e);
			}
			const double m = sum / static_cast<double>(book.size());
			for (auto &e : book) {
				field(e) -= m;
			}
		}
	}

      private:
	// Weighted sums of one pass: the exact total from every particle, the rest from every
	// stride-th (a mean over N/4 of 10,000 particles is within millimetres of the full one).
	struct Acc {
		// Fixed: Σw over all, and Σw, Σw², Σw·x... over the sampled particles. No shift is
		// needed: the weights' total is below 2^32, so Σw² ≤ (Σw)² < 2^64 and, with int32
		// positions and int16 a, b, |Σw·x| < 2^32 · 2^31 = 2^63.
		std::uint64_t t = 0, w = 0, w2 = 0, t2 = 0;
		double t2d = 0;
		bool full2 = false;
		std::int64_t sx = 0, sy = 0, sz = 0, sa = 0, sb = 0;
		double td = 0, wd = 0, w2d = 0, dx = 0, dy = 0, dz = 0, da = 0, db = 0;

		void total(wt_t wt) noexcept
		{
			if constexpr (kFixed) {
				t += wt;
			} else {
				td += wt;
			}
		}
		template <class U> void set_total(U v) noexcept
		{
			if constexpr (kFixed) {
				t = v;
			} else {
				td = v;
			}
		}
		/// Σw² over every particle (then the ESS is exact, not sampled).
		template <class U> void set_total2(U v) noexcept
		{
			full2 = true;
			if constexpr (kFixed) {
				t2 = v;
			} else {
				t2d = v;
			}
		}
		/// @p q's weight, scale, heading and bias; its current position (x, y, z).
		void add(const P &q, pos_t x, pos_t y, hgt_t z) noexcept
		{
			add(q, x, y, z, q.w);
		}
		void add(const P &q, pos_t x, pos_t y, hgt_t z, wt_t wt) noexcept
		{
			if constexpr (kFixed) {
				const std::int64_t wi = wt;
				w += wt;
				w2 += std::uint64_t{wt} * wt;
				sx += wi * x;
				sy += wi * y;
				sz += wi * z;
				sa += wi * q.a;
				sb += wi * q.b;
			} else {
				wd += wt;
				w2d += wt * wt;
				dx += wt * x;
				dy += wt * y;
				dz += wt * z;
				da += wt * q.a;
				db += wt * q.b;
			}
		}
	};

	static constexpr wt_t unit() noexcept
	{
		if constexpr (kFixed) {
			return 65535u;
		} else {
			return 1.0;
		}
	}

	// New weight = old × f × h. Fixed: w f h / 2^32 (f, h < 2^16, so no overflow); the total
	// only shrinks, and when it falls below 2^24 a shift pass restores it (rare: resampling
	// resets the weights every few updates). Double: normalized by the previous total.
	static wt_t reweigh(wt_t w, wt_t f, wt_t h, double norm) noexcept
	{
		if constexpr (kFixed) {
			(void)norm;
			return static_cast<wt_t>((std::uint64_t{w} * f * h) >> 32);
		} else {
			return w * f * h * norm;
		}
	}

	// One factor: w f / 2^16.
	static auto sq(wt_t w) noexcept
	{
		if constexpr (kFixed) {
			return std::uint64_t{w} * w;
		} else {
			return w * w;
		}
	}

	static wt_t reweigh1(wt_t w, wt_t f, double norm) noexcept
	{
		if constexpr (kFixed) {
			(void)norm;
			return static_cast<wt_t>((std::uint64_t{w} * f) >> 16);
		} else {
			return w * f * norm;
		}
	}

	void accumulate(const Motion &m) noexcept
	{
		diff_.dt += m.dt > 0 ? m.dt : 0;
		diff_.ax += m.dx;
		diff_.ay += m.dy;
		diff_.extra_theta_var += m.extra_theta_sigma * m.extra_theta_sigma;
	}

	void summarize(const Acc &a) noexcept
	{
		const double sd = static_cast<double>(stride_);
		if constexpr (kFixed) {
			const double wq = static_cast<double>(a.w);
			stats_.w_sum = static_cast<double>(a.t);
			const double tq = static_cast<double>(a.t);
			stats_.ess =
				a.full2 ? (a.t2 > 0 ? tq * tq / static_cast<double>(a.t2) : 0.0)
					: (a.w2 > 0 ? wq * wq / static_cast<double>(a.w2) * sd
						    : 0.0);
			const double inv = a.w > 0 ? 1.0 / wq : 0.0;
			stats_.mx = static_cast<double>(a.sx) * inv / fx::kQ10One;
			stats_.my = static_cast<double>(a.sy) * inv / fx::kQ10One;
			stats_.mz = static_cast<double>(a.sz) * inv / fx::kQ10One + hm_.floor_z_m;
			stats_.qa = static_cast<double>(a.sa) * inv / T::kRotOne;
			stats_.qb = static_cast<double>(a.sb) * inv / T::kRotOne;
		} else {
			stats_.w_sum = a.td;
			stats_.ess = a.full2 ? (a.t2d > 0 ? a.td * a.td / a.t2d : 0.0)
					     : (a.w2d > 0 ? a.wd * a.wd / a.w2d * sd : 0.0);
			const double inv = a.wd > 0 ? 1.0 / a.wd : 0.0;
			stats_.mx = a.dx * inv;
			stats_.my = a.dy * inv;
			stats_.mz = a.dz * inv + hm_.floor_z_m;
			stats_.qa = a.da * inv;
			stats_.qb = a.db * inv;
		}
		stats_.ess =
			stats_.ess > static_cast<double>(n_) ? static_cast<double>(n_) : stats_.ess;
		stats_valid_ = true;
	}

	// After a reweighing pass: statistics, normalization for the next pass, and the
	// measurement's marginal likelihood.
	double finish(const Acc &a) noexcept
	{
		summarize(a);
		double lik;
		if constexpr (kFixed) {
			// Σw' = (65535²/2^32) Σ w F H for factors F, H in (0, 1].
			lik = static_cast<double>(a.t) / static_cast<double>(prev_total_) *
			      (4294967296.0 / (65535.0 * 65535.0));
			if (a.t == 0) {
				// The measurement contradicted every particle beyond integer range.
				reset_weights();
				return 0;
			}
			std::uint64_t t = a.t;
			if (t < (1u << 24)) {
				// Bring the total back into [2^31, 2^32): every weight shifts alike.
				int sh = 0;
				while ((t << (sh + 1)) <= 0xFFFFFFFFull) {
					sh++;
				}
				for (auto &q : p_) {
					q.w <<= sh;
				}
				t <<= sh;
				stats_.w_sum = static_cast<double>(t);
			}
			prev_total_ = t;
		} else {
			lik = a.td; // norm_ made the previous total 1
			if (!(a.td > 0)) {
				reset_weights();
				return 0;
			}
			norm_ = 1.0 / a.td;
		}
		return lik > 1 ? 1 : lik;
	}

	void second_moments() noexcept
	{
		// The spread only sizes the kernel and the reported σ: every 4th sampled particle
		// (every 64th of 10,000) is plenty.
		double sw = 0, vx = 0, vy = 0, vz = 0, sm = 0, s2 = 0, sc = 0, ssn = 0;
		const std::size_t step = n_ >= 4096 ? 4 * stride_ : stride_;
		for (std::size_t i = 0; i < n_; i += step) {
			const double w = static_cast<double>(p_[i].w);
			pos_t x, y;
			hgt_t z;
			position(p_[i], x, y, z);
			const double dx = T::pos_m(x) - stats_.mx;
			const double dy = T::pos_m(y) - stats_.my;
			const double dz = T::pos_m(z) + hm_.floor_z_m - stats_.mz;
			const double a = T::rot_a(p_[i].a), b = T::rot_a(p_[i].b);
			const double ss = a * a + b * b; // s²
			sw += w;
			vx += w * dx * dx;
			vy += w * dy * dy;
			vz += w * dz * dz;
			const double sq = std::sqrt(ss); // IEEE sqrt: correctly rounded everywhere
			sm += w * sq;
			s2 += w * ss;
			if (sq > 0) {
				sc += w * (a / sq); // cos θ, sin θ
				ssn += w * (b / sq);
			}
		}
		if (sw > 0) {
			stats_.vx = vx / sw;
			stats_.vy = vy / sw;
			stats_.vz = vz / sw;
			stats_.s_mean = sm / sw;
			stats_.s_var = s2 / sw - stats_.s_mean * stats_.s_mean;
			stats_.s_var = stats_.s_var < 0 ? 0 : stats_.s_var;
			stats_.theta_r = std::sqrt(sc * sc + ssn * ssn) / sw;
		}
	}

	void count_copies() noexcept
	{
		refresh_spread(); // spread of the cloud as weighted now; stats_.w_sum is the exact total
		if constexpr (kFixed) {
			systematic_counts(&p_[0].w, sizeof(P), n_, rng_.next(),
					  static_cast<std::uint64_t>(stats_.w_sum));
		} else {
			systematic_counts(&p_[0].w, sizeof(P), n_, rng_.next(), stats_.w_sum);
		}
	}

	// Where a particle is now: its epoch start plus q times the epoch's VIO displacement.
	void position(const P &q, pos_t &x, pos_t &y, hgt_t &z) const noexcept
	{
		x = q.x, y = q.y, z = q.z;
		T::move(x, y, z, q.a, q.b, epoch_);
	}
	void materialize(P &q) const noexcept
	{
		T::move(q.x, q.y, q.z, q.a, q.b, epoch_);
	}

	// The epoch's displacement is the sum of VIO's steps since the stored positions, carried in
	// double and rounded once: rounding every 60 Hz step to 1/1024 m would add a random walk
	// of ~0.3 mm per step to z (30 mm over a 3-minute trace), and z has little else to hold it.
	void advance(const Motion &m) noexcept
	{
		carry_[0] += m.dx, carry_[1] += m.dy, carry_[2] += m.dz;
		Motion c;
		c.dx = carry_[0], c.dy = carry_[1], c.dz = carry_[2];
		epoch_ = T::step(c);
	}
	// The stored positions now include epoch_: keep only what its rounding left out.
	void start_epoch() noexcept
	{
		double d[3];
		T::step_m(epoch_, d);
		for (int k = 0; k < 3; k++) {
			carry_[k] -= d[k];
		}
		epoch_ = typename T::Step{};
	}
	// Make every stored position current and start a new epoch.
	void materialize() noexcept
	{
		if (!epoch_.moving) {
			return;
		}
		for (auto &q : p_) {
			materialize(q);
		}
		start_epoch();
	}

	// The epoch's process noise as a kernel: heading drift σθ √Δt (plus VIO's extra), and the
	// distance noise as an isotropic position σ of σ_d times the distance travelled.
	typename T::Jitter process_jitter() noexcept
	{
		jp_th_ = fx::det::sqrt(diff_.dt * pm_.heading_sigma_rad * pm_.heading_sigma_rad +
				       diff_.extra_theta_var);
		jp_pos_ = pm_.distance_sigma *
			  fx::det::sqrt(diff_.ax * diff_.ax + diff_.ay * diff_.ay);
		return T::jitter_step(jp_pos_, jp_pos_, 0.0, jp_th_, 0.0, pm_);
	}
	static double hyp(double a, double b) noexcept
	{
		return fx::det::sqrt(a * a + b * b);
	}

	struct HeightLimits {
		hgt_t lo, hi;
		hgt_t clamp(hgt_t z) const noexcept
		{
			return z < lo ? lo : (z > hi ? hi : z);
		}
	};
	HeightLimits height_limits() const noexcept
	{
		return {T::hgt(hm_.min_m - 5 * hm_.edge_sigma_m),
			T::hgt(hm_.max_m + 5 * hm_.edge_sigma_m)};
	}

	std::uint32_t copies(std::size_t i) const noexcept
	{
		return static_cast<std::uint32_t>(p_[i].w);
	}

	double clamp_scale(double s) const noexcept
	{
		return s < pm_.scale_min ? pm_.scale_min : (s > pm_.scale_max ? pm_.scale_max : s);
	}

	std::size_t n_;
	Rng rng_;
	ProcessModel pm_;
	HeightModel hm_;
	std::vector<P> p_;
	std::vector<typename T::RangeTable> range_tab_;
	typename T::HeightTable height_tab_;
	std::vector<typename T::HeadingTable> heading_tab_;
	Diffusion diff_{};
	typename T::Step epoch_{};    // VIO displacement since the stored positions
	double carry_[3] = {0, 0, 0}; // VIO displacement not yet in stored positions [m]
	std::vector<std::uint16_t> d2_tab_ =
		std::vector<std::uint16_t>(FixedTraits::kD2Entries + 1);
	double jp_th_ = 0, jp_pos_ = 0;            // the current epoch's process noise
	std::vector<typename T::Kick> book_;       // resampling's kernel steps
	std::vector<typename T::Nudge> pbook_;     // ... and process-noise steps
	std::uint64_t prev_total_ = 0xFFFFFFFFull; // fixed: the previous exact total
	double norm_ = 1.0;                        // double: reciprocal of the previous total
	CloudStats stats_{};
	bool stats_valid_ = false;
	std::size_t last_distinct_ = 0;
	std::size_t stride_ = 1;
};

} // namespace lodestone::pf
